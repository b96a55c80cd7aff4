"""Laundry: fold a t-shirt (right sleeve, left sleeve, then in half), the simulated lab's second task.

The same fields as bowl.py (training, model and data are bowl.py's, unchanged); what differs is the
task, its episode length and the collection-time defaults, which follow the paper's Laundry rates:
430 robot demonstrations in 300 minutes (41.9 s each: a 30 s episode plus 11.9 s of reset) and 590
human demonstrations in 100 minutes (10.2 s each: the person folds about 4x faster, a 7.5 s
recording plus 2.7 s to lay the shirt out again).

Collect robot demonstrations (the bimanual scripted teleoperator, ALOHA HDF5):
  python -m experiments.collect --config=laundry.py --embodiment=robot --episodes=100 --out=data/laundry/robot
A CPU-sized run (2 episodes of 6 s at small images: 561 s on the loaded 2-core CPU, mostly
compilation; 6 s leaves time for the first stage only, so 0-1 points):
  python -m experiments.collect --config=laundry.py:smoke --embodiment=robot --episodes=2 --out=data/smoke_laundry
Unseen shirt colors (the paper's held-out test): --config.env.shirt_colors=heldout to evaluate
with them; a sweep takes --shirt_colors=train,heldout (its runs train on the training colors).

Build the robot dataset (robot_dataset/laundry; episodes of another task are skipped) and train:
  python -m data_pipelines.build --config=laundry.py --robot=data/laundry/robot --out=data/tfds
  python -m experiments.cotrain --config=laundry.py --config.method=act --config.data.source=tfds \
    --config.data.robot_dataset=data/tfds/robot_dataset/laundry/1.1.0 --workdir=runs/laundry_act

Evaluate trained policies (40 episodes: the paper's 8 shirt poses x 5, egomimic_jax/eval/
conditions.make_laundry; 30 s each; points = stages folded, SR = all 3, and each stage's rate), and
on the unseen shirt colors:
  python -m experiments.evaluate --config=laundry.py --checkpoints=runs/laundry_act \
    --out=results/laundry
  python -m experiments.evaluate --config=laundry.py --config.env.shirt_colors=heldout \
    --checkpoints=runs/laundry_act --out=results/laundry_heldout_colors
Whole tables: python -m experiments.sweep --config=laundry.py ... (Table I's Laundry points, SR).
Its columns of a whole Table I in one sitting on one GPU (bowl.py's quick sizes, its own 64 + 64
episodes; the folder then goes into the bowl sweep's --columns):
  python -m experiments.sweep --config=laundry.py:quick \
    --methods=act,mimicplay,egomimic_no_human,egomimic --parallel=4 --out=sweeps/quick_laundry

Expected: the teleoperator folds the shirt (all 3 stages) in 99 of 100 MJX episodes of 30 s in
the scene as it is (solver tolerance 1e-6; Wilson 95% 95-100%;
docs/results/laundry_quality_mjx_cpu_{n40,seed1_n60}_tol1e-6.json, bench/expert_quality.py --task
laundry); the simulated person in 88 of 88 recordings of 7.5 s.

Collect human demonstrations (the simulated person folding with both hands, Aria MPS folders);
the hand dataset has a laundry config (hand_dataset/laundry):
  python -m experiments.collect --config=laundry.py --embodiment=hand --episodes=100 --out=data/laundry/aria
  python -m data_pipelines.build --config=laundry.py --hand=data/laundry/aria --out=data/tfds
"""

from __future__ import annotations

import ml_collections

from experiments.configs import bowl


def get_config(arg: str | None = None) -> ml_collections.ConfigDict:
  if arg not in (None, "", "smoke", "quick"):
    raise ValueError(f"laundry.py: unknown variant {arg!r}; expected '', 'smoke' or 'quick'")
  c = bowl.get_config(arg)
  c.task = "laundry"
  c.env.episode_s = 6.0 if arg == "smoke" else 30.0
  c.env.shirt_colors = "train"  # "heldout": the unseen-color test
  c.collect.reset_overhead_s = 300 * 60 / 430 - 30.0  # 11.9 s: the paper's 430 demos in 300 min
  c.collect.hand.episode_s = 4.0 if arg == "smoke" else 7.5
  c.collect.hand.reset_overhead_s = 100 * 60 / 590 - 7.5  # 2.7 s: 590 demos in 100 min
  return c
