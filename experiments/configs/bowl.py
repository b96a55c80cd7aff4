"""Continuous Object-in-Bowl, the simulated lab's first task.

Collect robot demonstrations (scripted teleoperator, ALOHA HDF5):
  python -m experiments.collect --config=bowl.py --embodiment=robot --episodes=100 --out=data/bowl/robot
A CPU-sized run (2 short episodes at small images, about 5 minutes on 2 cores, mostly compilation):
  python -m experiments.collect --config=bowl.py:smoke --embodiment=robot --episodes=2 --out=data/smoke

Train a policy (methods: egomimic, egomimic_no_human, act, mimicplay, no_line, no_line_no_mask,
no_action_norm, no_hand_data; see egomimic_jax/train/methods.py):
  python -m experiments.cotrain --config=bowl.py --config.method=egomimic --workdir=runs/egomimic
A CPU-sized run (tiny model, 48x64 head images, 300 steps): its first run collects 4 robot
episodes and 4 human recordings into data/smoke_sim/bowl and builds them (data.source="sim",
experiments/sim_data.py; about 6 minutes on 2 cores), later runs reuse them (about 1 minute):
  python -m experiments.cotrain --config=bowl.py:smoke --workdir=/tmp/smoke
The full-size config reads synthetic batches by default (data.source="synthetic"): that exercises
the pipeline but learns nothing about the task; --config.data.source=sim collects and builds
data.sim.robot_episodes (100) first. To train on demonstrations of your own, build the dataset
and point the config at it (a method without human data):
  python -m data_pipelines.build --config=bowl.py --robot=data/bowl/robot --out=data/tfds
  python -m experiments.cotrain --config=bowl.py --config.method=act --config.data.source=tfds \
    --config.data.robot_dataset=data/tfds/robot_dataset/bowl/1.1.0 --workdir=runs/act
Methods with human data also need the hand dataset, built from Aria recordings (MPS layout) at
data.head_hw, and --config.data.hand_dataset=data/tfds/hand_dataset/bowl/1.0.0:
  python -m experiments.collect --config=bowl.py --embodiment=hand --episodes=100 --out=data/bowl/aria
  python -m data_pipelines.build --config=bowl.py --hand=data/bowl/aria --out=data/tfds

Evaluate trained policies together (one batched MJX program per architecture; 45 episodes on the
paper's 9 bowl/toy placements, 40 s each), in the default scene or the new one:
  python -m experiments.evaluate --checkpoints=runs/act,runs/egomimic --episodes=45 --scene=new \
    --out=results/bowl_new
Whole tables and the scaling experiment: experiments/sweep.py, experiments/scaling.py.

bowl.py:cpu is the same pipeline sized for a 2-core CPU (48x64 head and 32x40 wrist images, a 1.7 M
parameter model, 4000 steps): collect, build and train with --config=bowl.py:cpu throughout.
bowl.py:quick is a whole Table I (ACT, MimicPlay, EgoMimic without and with human data) in one
sitting on one GPU: it collects and builds its own 64 + 64 episodes, then trains the four at once:
  python -m experiments.sweep --config=bowl.py:quick \
    --methods=act,mimicplay,egomimic_no_human,egomimic --parallel=4 --scenes=default,new \
    --out=sweeps/quick
At its 3000 steps every method scored 0 on the paper's grid (one H200, 2026-12-24). With
--config.train.steps=10000 (two methods at once, about 1,550 s of commands on one H200,
2026-12-25) ACT, MimicPlay, EgoMimic w/o human and EgoMimic score 0.27, 0.18, 0.33 and 0.44
points per episode on their training scenes (--layout=collected) and 0.22, 0.00, 0.13 and 0.13
on new placements drawn like the collection's (--layout=random), at most 0.09 on the grid
(README, "Results").

Expected: the teleoperator scores 5.04 points per 40 s episode on average (100 MJX episodes in
the scene as it is, solver tolerance 1e-6; 95% bootstrap 4.79-5.28, median 6;
docs/results/expert_quality_mjx_cpu_tol1e-6_seed*.json, docs/PERFORMANCE.md). On one H100 the
robot collection makes about 40 demonstrations of 40 s a minute and the human one about 50
recordings of 20 s once compiled (first batch's compile about a minute; docs/PERFORMANCE.md,
sections "Collection" and "Human recordings").
"""

from __future__ import annotations

import ml_collections


def get_config(arg: str | None = None) -> ml_collections.ConfigDict:
  c = ml_collections.ConfigDict()
  c.task = "bowl"
  c.seed = 0

  c.env = ml_collections.ConfigDict()
  c.env.episode_s = 40.0
  c.env.scene_variant = "default"

  c.collect = ml_collections.ConfigDict()
  c.collect.batch = 32  # episodes simulated at once
  c.collect.chunk_steps = 250  # control steps per device->host transfer (5 s)
  # Camera frames' environments rendered at once. 8: on an H100 the program with 32 frames of
  # the 240x320 head camera per map step did not compile in 60 s, with 8 in 3.8 s; on an H200
  # 8 renders a chunk in 201 ms where 32 takes 138 ms (docs/PERFORMANCE.md, 2026-12-24).
  c.collect.render_chunk = 8
  c.collect.head_hw = (240, 320)  # cam_high, rendered at 30 fps
  c.collect.wrist_hw = (120, 160)  # wrist cameras, rendered at 50 Hz
  c.collect.compression = 4  # gzip level of the image datasets (0: none)
  c.collect.write_threads = 0  # threads writing frames (0: one per core; 1: inline)
  c.collect.reset_overhead_s = 10.0  # teleoperator's time to reset a robot episode
  # XLA's deterministic ops in the collection's programs: the same files from every run on one
  # GPU, at about 4% more time (egomimic_jax/repeatable.py); no effect on the CPU
  c.collect.deterministic = True
  # The human demonstrator (--embodiment=hand): Aria-like recordings, continuous task.
  c.collect.hand = ml_collections.ConfigDict()
  c.collect.hand.batch = 16
  c.collect.hand.episode_s = 20.0  # one continuous recording (about 4 cycles of the task)
  c.collect.hand.chunk_s = 5.0  # simulated time per device->host transfer
  c.collect.hand.rgb_size = 512  # raw fisheye RGB, square (a real Aria records 1408 x 1408)
  # Fisheye frames rendered at once (lax.map), per device: at 512x512, 2 at once did not compile
  # in 180 s on one H100 and 1 compiled in 2.3 s (2026-12-24; bench/bench_record_compile.py).
  c.collect.hand.render_chunk = 1
  c.collect.hand.reset_overhead_s = 1.0  # a person resets the toy by hand in about a second
  c.collect.hand.scene_variant = "default"  # "new": table, background and light robots never see
  c.collect.hand.tracking_noise = 0.004  # m, hand-tracking error (slow offset + jitter)
  c.collect.hand.dropout_rate = 0.02  # per frame and hand: chance a short tracking dropout starts

  _add_training(c)

  if arg == "smoke":
    c.env.episode_s = 6.0
    c.collect.batch = 2
    c.collect.chunk_steps = 100
    c.collect.head_hw = (48, 64)
    c.collect.wrist_hw = (32, 40)
    c.collect.hand.update(batch=2, episode_s=4.0, chunk_s=2.0, rgb_size=96)
    _shrink_training(c)
    c.data.source = "sim"  # a first run collects and builds its tiny datasets, then trains
    c.data.sim.update(root="data/smoke_sim", robot_episodes=4, hand_episodes=4)
  elif arg == "cpu":
    _cpu_sized(c)
    c.data.source = "sim"  # the CPU pilots' 24 + 24 (README "Results")
    c.data.sim.update(root="data/cpu_sim", robot_episodes=24, hand_episodes=24)
  elif arg == "quick":
    _quick_sized(c)
    c.data.source = "sim"
    c.data.sim.update(root="data/quick_sim", robot_episodes=64, hand_episodes=64)
  elif arg not in (None, ""):
    raise ValueError(f"bowl.py: unknown variant {arg!r}; expected '', 'smoke', 'cpu' or 'quick'")
  # The loader does not resize: training reads the collected sizes. One shared value each, so a
  # command-line override of either field (collect.head_hw or data.head_hw) sets both.
  c.data.head_hw = c.collect.get_ref("head_hw")
  c.data.wrist_hw = c.collect.get_ref("wrist_hw")
  return c


def _add_training(c: ml_collections.ConfigDict) -> None:
  """Fields of experiments.cotrain. Paper architecture and optimizer; sim-sized data.

  The paper trains 120k steps at batch 128 on 480x640 Aria frames; the simulated lab's budget is
  about 5 minutes of one H100 per policy (DESIGN.md 3.3), hence smaller images, batch and steps
  here. The sim-default step (240x320 head, 120x160 wrists, 64 + 64) runs 14.4 steps/s on one
  H100 and 15.9 on one H200 (docs/PERFORMANCE.md, "Training"): the 5000 steps below take about
  6 minutes of one H100 after a compile of about 2 minutes. At the paper's setting (480x640 head
  and wrist cameras, 64 + 64) the step runs 4.7 steps/s on one H100, so the paper's 120k steps take
  about 7 hours there (bench/bench_train.py --setting paper).
  """
  placeholder = ml_collections.config_dict.placeholder
  c.method = "egomimic"

  c.model = ml_collections.ConfigDict()
  c.model.hidden = 512
  c.model.heads = 8
  c.model.ff = 3200
  c.model.enc_layers = 4
  c.model.dec_layers = 7
  c.model.cvae_layers = 4
  c.model.latent = 32
  c.model.dropout = 0.1
  c.model.backbone_widths = (64, 128, 256, 512)  # ResNet18
  c.model.backbone_blocks = (2, 2, 2, 2)
  c.model.backbone_norm = "group"  # "frozen_bn" with ImageNet weights (models/torch_import.py)
  c.model.backbone_groups = 32
  c.model.dtype = "auto"  # bfloat16 compute (params float32) on accelerators, float32 on CPU
  c.model.planner = ml_collections.ConfigDict()  # MimicPlay's stage 1
  c.model.planner.modes = 5
  c.model.planner.waypoints = 10
  c.model.planner.mlp = (400, 400)

  c.loss = ml_collections.ConfigDict()
  c.loss.kl_weight = 10.0
  c.loss.hand_weight = 1.0

  c.data = ml_collections.ConfigDict()
  # "synthetic": random batches of the documented shapes; "tfds": the built datasets below
  # (egomimic_jax/data/loader.py); "sim": the simulated lab's, collected and built into
  # data.sim.root first if missing (experiments/sim_data.py; the smoke and cpu variants' default).
  c.data.source = "synthetic"
  c.data.sim = ml_collections.ConfigDict()
  c.data.sim.root = "data/sim"  # <root>/<task>/{robot,aria,tfds}
  c.data.sim.robot_episodes = 100
  c.data.sim.hand_episodes = 100  # recorded only for methods that train on human data
  c.data.sim.seed = 0  # the collections' seed, one for every training seed (config.seed)
  # the human side beside the robot collection, the robot build in a child (sim_data.resolve's
  # `background`): "auto" (on hosts of 2 or more cores), "on" or "off"
  c.data.sim.background = "auto"
  c.data.robot_dataset = ""  # data.source=tfds: a built dataset folder (data_pipelines.build)
  c.data.hand_dataset = ""  # the hand dataset's folder, for methods with human data
  c.data.chunk = 100
  # data.head_hw / data.wrist_hw: the collected sizes, shared with collect.* in get_config.
  c.data.robot_batch = 64
  c.data.hand_batch = 64
  # Worker processes per dataset reading its batches: a number (0: threads in the training
  # process) or "auto" (a quarter of the cores each training gets, at most 8; threads on hosts of
  # fewer than 8 cores or where /dev/shm cannot hold the batches: data/loader.py auto_processes).
  # On a host with many cores the threads' Python is the loader's bound: on the GPU machine's 16
  # cores 8 processes read 5,179 sim-default samples/s, 4 read 2,741, threads 1,500
  # (docs/PERFORMANCE.md, "Robot dataset loader"); each process opens the dataset once.
  c.data.loader_processes = ml_collections.FieldReference("auto", field_type=object)
  # Where the visual mode is drawn (the same pixels either way): "host" (the loader, numpy),
  # "device" (the train step, data/device_overlay.py: a loader thread reads about 1.2x the
  # samples) or "auto" (the device on an accelerator, the host on a CPU backend, where
  # drawing on the device costs more). "host": the train steps compiled ahead
  # (train/precompile.py) are those of host-drawn batches; on the GPU host the loader reads about
  # 1.3x the samples with "device" (docs/PERFORMANCE.md).
  c.data.overlay_on = "host"
  # None: the method decides (methods.py); set to override. Honoured by the dataset loader.
  c.data.hand = placeholder(bool)
  c.data.mask = placeholder(bool)
  c.data.line = placeholder(bool)
  c.data.action_norm = placeholder(bool)

  c.train = ml_collections.ConfigDict()
  c.train.steps = 5000
  c.train.planner_steps = 5000  # MimicPlay's first stage
  c.train.log_every = 50
  c.train.checkpoint_every = 1000
  c.train.keep_checkpoints = 3
  c.train.async_checkpoints = True
  c.train.tensorboard = True  # only if tensorboardX or torch's SummaryWriter is installed
  c.train.distributed = "auto"  # jax.distributed.initialize(): "auto" (when JAX_COORDINATOR_ADDRESS
  #                               is set), True or False
  c.train.transfer_guard = True  # disallow implicit host<->device copies inside the hot loop
  c.train.optimizer = ml_collections.ConfigDict()
  c.train.optimizer.lr = 5e-5
  c.train.optimizer.weight_decay = 1e-4
  c.train.optimizer.warmup_steps = 0
  c.train.optimizer.decay_factor = 1.0  # robomimic's "linear" schedule; 1 = constant (the paper)
  c.train.optimizer.clip_norm = 10.0
  c.train.color_jitter = ml_collections.ConfigDict()
  c.train.color_jitter.enabled = True
  c.train.color_jitter.brightness = 0.3
  c.train.color_jitter.contrast = 0.3
  c.train.color_jitter.saturation = 0.3
  c.train.color_jitter.hue = 0.05


def _cpu_sized(c: ml_collections.ConfigDict) -> None:
  """A run that learns the task on a 2-core CPU: full 40 s episodes and the paper's 4 s chunks,
  small images and a small model (1.7 M parameters), batch 16 + 16, 4000 steps (ACT about 45
  minutes at 1.5 steps/s, EgoMimic longer). README "Results" reports what it reaches."""
  c.collect.batch = 8  # CPU batches above 16 environments stall in this jaxlib (PERFORMANCE.md)
  c.collect.head_hw = (48, 64)
  c.collect.wrist_hw = (32, 40)
  c.collect.hand.update(batch=8, rgb_size=128)
  c.model.update(hidden=128, heads=4, ff=512, enc_layers=2, dec_layers=3, cvae_layers=2, latent=16,
                 backbone_widths=(16, 32, 64), backbone_blocks=(1, 1, 1), backbone_groups=8)
  c.data.update(robot_batch=16, hand_batch=16)
  c.train.update(steps=4000, planner_steps=2000, checkpoint_every=500)
  c.train.optimizer.lr = 3e-4


def _quick_sized(c: ml_collections.ConfigDict) -> None:
  """A whole results table in one sitting on one GPU: collection, both builds, the four Table I
  trainings at once (experiments.sweep --parallel=4) and one batched evaluation in both scenes (on
  an H200, 2026-12-24: 1,562 s of commands in three calls, the sweep resuming in each; the table is
  in the README, stage times in docs/PERFORMANCE.md). The paper's model as in the sim default; what
  shrinks is the data (64 robot demonstrations and 64 human recordings, collected and built on the
  same machine), the images (a quarter of the sim default's pixels: the head camera's f = 66.6 px,
  so the toy spans about 5 to 12 pixels) and the training (3000 steps at 32 + 32, at twice the
  paper's learning rate for its 40x fewer steps). A session's device time and the little a session
  can carry between machines (no checkpoint of this model fits) are why a table must be made in one
  sitting."""
  c.collect.head_hw = (120, 160)
  c.collect.wrist_hw = (60, 80)
  c.collect.hand.rgb_size = 256
  c.data.update(robot_batch=32, hand_batch=32)
  # A save of this model's state held its run for about 5.6 s, some 100 steps' time (three runs at
  # once at 17.5 steps/s, one H200, 2026-12-25): every 2000 steps, not 500, costs a 10000-step run
  # 28 s of saves instead of 112. A stop (SIGTERM: a time box, a sweep) still saves its last step.
  c.train.update(steps=3000, planner_steps=1500, checkpoint_every=2000, keep_checkpoints=2)
  c.train.optimizer.lr = 1e-4


def _shrink_training(c: ml_collections.ConfigDict) -> None:
  c.model.update(hidden=32, heads=4, ff=64, enc_layers=1, dec_layers=2, cvae_layers=1, latent=8,
                 backbone_widths=(8, 16), backbone_blocks=(1, 1), backbone_groups=8)
  c.model.planner.update(modes=2, waypoints=4, mlp=(32, 32))
  c.data.update(chunk=8, robot_batch=4, hand_batch=4)
  c.train.update(steps=300, planner_steps=100, log_every=25, checkpoint_every=100)
  c.train.optimizer.lr = 1e-3  # a visible loss drop within a few hundred steps
