"""Collect demonstrations in the simulated lab and write them as a real lab would have them.

  python -m experiments.collect --config=bowl.py --embodiment=robot --episodes=100 --out=data/bowl/robot

Robot episodes are ALOHA HDF5 files (data_pipelines/aloha/hdf5_writer.py) plus the rig calibration
(`calibration.json`: head-camera intrinsics and distortion, T_camera_base per arm). Episodes run
batched in MJX; a rerun skips episodes already on disk, and files appear under their final names
only when complete.
"""

from __future__ import annotations

import pathlib
import shutil
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from absl import app, flags
from jax.sharding import PartitionSpec as P
from ml_collections import config_flags
from tqdm import tqdm

from data_pipelines.aloha import hdf5_writer
from egomimic_jax import cpu_runtime, repeatable
from egomimic_jax.eval import conditions as cond_lib
from egomimic_jax.sim import cameras as cam_lib
from egomimic_jax.sim import env as env_lib
from egomimic_jax.sim import garment, groceries_env, laundry_env, objects, scene, worlds
from egomimic_jax.train import sharding
from experiments import collection_settings, config_loading, write_pool


def define_flags() -> None:
  """The command line's flags; defined only when this module runs as a program, so that other
  entry points (experiments.cotrain through sim_data) can import its functions."""
  config_flags.DEFINE_config_file("config", None,
                                  "Task config (bowl.py, laundry.py, groceries.py; [:smoke]).")
  flags.DEFINE_enum("embodiment", "robot", ["robot", "hand"], "Who demonstrates.")
  flags.DEFINE_integer("episodes", 10, "Number of episodes (ids 0..N-1).")
  flags.DEFINE_string("out", None, "Output folder.")


_BAR = "{l_bar}{bar}| {n:.1f}/{total} episodes [{elapsed}<{remaining}{postfix}]"
HEAD_OFFSETS = (0, 2, 3)  # head frames in each 5-step (100 ms) block: 30 fps on the 50 Hz clock


def head_indices(steps: int) -> np.ndarray:
  """The control steps (of a chunk of `steps`, a multiple of 5) the head camera is rendered at."""
  return np.array([b + k for b in range(0, steps, 5) for k in HEAD_OFFSETS])


def render_items(render, poses, fields, light, chunk: int):
  """render(cameras.Snapshot) of every (episode, frame) item: poses' leaves (B, n, ...), fields and
  light (B, ...) per episode, `chunk` items at a time (cameras.map_frames) -> render's outputs
  with leading axes (B, n)."""
  return cam_lib.map_frames(lambda p, ep: render(cam_lib.Snapshot(p, *ep)), poses, (fields, light),
                            chunk)


def rig_calibration(env: env_lib.BowlEnv, head_hw) -> dict:
  """Nominal rig calibration (the per-episode mount perturbation is, as in a lab, not in it)."""
  return cam_lib.rig_calibration(env.mj_model, head_hw)


class RobotCollector:
  """Batched robot episodes: the teleoperator in MJX, the cameras rendered, ALOHA HDF5 written.

  The batch's episodes are split over the mesh's data axis (default: every device of the
  process), so one GPU or all GPUs of a host collect; a batch must be a multiple of the device
  count (`run_batches` rounds it up). Nothing moves between devices: each simulates and renders
  its own episodes. An episode is a function of (seed, id) for a given batch size and device
  count; another split changes the physics at float-rounding level (1e-8 m after a step), which
  contacts can grow into another outcome (tests/test_collect_devices.py)."""

  def __init__(self, cfg, mesh=None):
    self.cfg = cfg
    self.mesh = sharding.make_mesh() if mesh is None else mesh
    # The config's `env` fields are the task's env config fields (laundry: also shirt_colors).
    self.env = worlds.make(worlds.env_config(cfg.task, **cfg.env.to_dict()))
    self.expert = worlds.make_expert(self.env)
    self.rig = cam_lib.CameraRig.build(self.env.mj_model, tuple(cfg.collect.head_hw),
                                       tuple(cfg.collect.wrist_hw))
    self.chunk = int(cfg.collect.chunk_steps)
    if self.chunk % 5 or self.env.cfg.episode_steps % self.chunk:
      raise ValueError(f"collect.chunk_steps={self.chunk}: expected a multiple of 5 dividing the "
                       f"episode's {self.env.cfg.episode_steps} steps")
    self.render_chunk = int(cfg.collect.render_chunk)
    self.pool = write_pool.from_config(cfg)  # frames' deflate
    data = sharding.data_sharding(self.mesh)  # every leaf's leading axis is the batch
    det = collection_settings.deterministic(cfg)  # the same files from run to run
    self._init = repeatable.jit(jax.vmap(self._init_one), det, in_shardings=(data, data),
                                out_shardings=data)
    self._sim = repeatable.jit(jax.vmap(self._sim_one), det, donate_argnums=0,
                               out_shardings=data)
    # Per device, so that its lax.map over (episode, frame) items walks its own episodes only.
    spec = P(sharding.DATA_AXIS)
    self._render = repeatable.jit(jax.shard_map(self._render_frames, mesh=self.mesh,
                                                in_specs=spec, out_specs=spec), det)

  @property
  def devices(self) -> int:
    return self.mesh.devices.size

  def _init_one(self, k_env, k_expert):
    s = self.env.reset(k_env)
    return s, self.expert.init(s, k_expert)

  def _sim_one(self, carry):
    """chunk_steps control steps of one environment: per step (T = chunk_steps) its observation,
    the teleoperator's action and the cameras' poses (cameras.Pose), all before the step."""
    env, expert = self.env, self.expert

    def step(c, _):
      s, x = c
      obs = env.observe(s)
      x, a = expert.act(x, s)
      rec = dict(qpos=obs["qpos"], qvel=obs["qvel"], action=a, t=s.t,
                 pose=cam_lib.pose_of(s.data))
      return (env.step(s, a), x), rec

    return jax.lax.scan(step, carry, None, length=self.chunk)

  def _render_frames(self, pose, t, fields, light):
    """A chunk's frames from the poses `_sim` recorded (leaves (B, T, ...)), t (B, T), the
    environments' geom fields and lights (B, ...): the wrist cameras at every step, the head camera
    at HEAD_OFFSETS of every 5-step block, `render_chunk` frames' environments at a time.
    -> dict(left_wrist, right_wrist (B, T, h, w, 3)), dict(rgb (B, F, H, W, 3), t (B, F))."""
    head_idx = head_indices(t.shape[1])
    rgb = lambda render: (lambda snap: render(snap)[0])
    wrists = render_items(rgb(self.rig.render_wrists), pose, fields, light, self.render_chunk)
    head = render_items(rgb(self.rig.render_head), jax.tree.map(lambda v: v[:, head_idx], pose),
                        fields, light, self.render_chunk)
    return (dict(left_wrist=wrists[:, :, 0], right_wrist=wrists[:, :, 1]),
            dict(rgb=head, t=t[:, head_idx]))

  def _run(self, carry):
    """chunk_steps control steps of the batch: physics and teleoperator in one program, the
    cameras in another (each compiles apart; the cameras at bounded batch) -> (carry, steps: qpos,
    qvel, action, t, left_wrist, right_wrist (B, T, ...), head: rgb, t (B, F, ...))."""
    carry, rec = self._sim(carry)
    snap = cam_lib.snapshot(carry[0])
    wrists, head = self._render(rec.pop("pose"), rec["t"], snap.fields, snap.light)
    return carry, dict(rec, **wrists), head

  def collect(self, ids, out: pathlib.Path, seed: int, n_real: int | None = None, bar=None):
    """Simulates episodes `ids` (one compiled batch); the first `n_real` are written to `out`,
    the rest (padding of a short last batch) to a scratch folder that is removed."""
    cfg, env = self.cfg, self.env
    n_real = len(ids) if n_real is None else n_real
    pad_dir = out / ".pad"
    carry = self._init(*cond_lib.collection_keys(seed, ids))
    scene_info = jax.device_get(_scene_info(env, carry[0]))
    if n_real < len(ids):
      pad_dir.mkdir(exist_ok=True)
    writers = [hdf5_writer.EpisodeWriter((out if b < n_real else pad_dir) / f"episode_{i:06d}.hdf5",
                                         head_hw=tuple(cfg.collect.head_hw),
                                         wrist_hw=tuple(cfg.collect.wrist_hw),
                                         compression=cfg.collect.compression,
                                         pool=self.pool)
               for b, i in enumerate(ids)]
    dt_ns = int(round(1e9 / env.cfg.control_hz))
    try:
      n_chunks = env.cfg.episode_steps // self.chunk
      pending = self._run(carry)
      for k in range(n_chunks):
        carry, steps, head = pending
        if k + 1 < n_chunks:  # dispatched before this chunk is written: the two overlap
          pending = self._run(carry)
        steps, head = jax.device_get((steps, head))
        for b, w in enumerate(writers):
          w.append_steps(qpos=steps["qpos"][b], qvel=steps["qvel"][b], action=steps["action"][b],
                         timestamp_ns=steps["t"][b].astype(np.int64) * dt_ns,
                         left_wrist=steps["left_wrist"][b], right_wrist=steps["right_wrist"][b])
          w.append_head(head["rgb"][b], head["t"][b].astype(np.int64) * dt_ns)
        if bar is not None:  # fractional progress; rounded so the bar ends exactly at its total
          bar.n = min(bar.total, round(bar.n + n_real / n_chunks, 6))
          bar.refresh()
      s, x = jax.device_get(carry)
    except BaseException:
      for w in writers:
        w.abort()
      raise
    points = []
    for b, (i, w) in enumerate(zip(ids, writers)):
      pts = int(s.task.points[b])
      points.append(pts)
      w.close(dict(
          sim=True, embodiment="robot", task=cfg.task, episode=int(i), seed=int(seed),
          control_hz=float(env.cfg.control_hz), head_fps=30.0, episode_s=float(env.cfg.episode_s),
          collection_time_s=float(env.cfg.episode_s + cfg.collect.reset_overhead_s),
          points=pts, blowup=bool(s.blowup[b]), **_episode_meta(env, s, x, b, scene_info)))
    if n_real < len(ids):
      shutil.rmtree(pad_dir)
    return points[:n_real]


def _scene_info(env, s) -> dict:
  """Per-episode scene facts of a batch of reset states (device arrays)."""
  mount = s.fields["body_pos"][:, [env.mount_body[a] for a in scene.ARMS]]
  if isinstance(env, laundry_env.LaundryEnv):
    return dict(color=s.color, layout=s.layout, rgb=s.fields["geom_rgba"][:, env.panel_geom[0], :3],
                mount=mount)
  if isinstance(env, groceries_env.GroceriesEnv):
    packs = jnp.stack([s.data.qpos[:, q:q + 7] for q in env.pack_qadr], axis=1)
    return dict(bag_xy=s.bag_xy, packs=packs, mount=mount)
  return dict(toy=s.toy, bowl=s.bowl, bowl_pose=s.data.qpos[:, env.bowl_qadr:env.bowl_qadr + 7],
              toy_pose=s.data.qpos[:, env.toy_qadr:env.toy_qadr + 7], mount=mount)


def _episode_meta(env, s, x, b, info) -> dict:
  """The task's part of episode b's metadata (host arrays of the final batch state)."""
  if isinstance(env, laundry_env.LaundryEnv):
    return dict(stage_steps=s.task.stage_t[b].tolist(), expert_tries=x.tries[b].tolist(),
                scene=dict(variant=env.cfg.scene_variant, shirt_colors=env.cfg.shirt_colors,
                           shirt_color=int(info["color"][b]), shirt_rgb=info["rgb"][b].tolist(),
                           shirt_layout=info["layout"][b].tolist(), panels=list(garment.PANELS),
                           mount_pos=info["mount"][b].tolist()))
  if isinstance(env, groceries_env.GroceriesEnv):
    bag_xy = info["bag_xy"][b]
    at = np.flatnonzero(np.all(np.abs(groceries_env.BAG_POSITIONS - bag_xy) < 1e-6, axis=1))
    return dict(opened=bool(s.task.opened[b]), packed=s.task.packed[b].tolist(),
                expert_repicks=int(x.repicks[b]), expert_regrasps=int(x.regrasps[b]),
                scene=dict(variant=env.cfg.scene_variant, bag_xy=bag_xy.tolist(),
                           bag_position=int(at[0]) if at.size else -1,
                           pack_poses=info["packs"][b].tolist(), mount_pos=info["mount"][b].tolist()))
  return dict(n_filled=int(s.task.n_filled[b]), n_emptied=int(s.task.n_emptied[b]),
              expert_cycles=int(x.cycles[b]),
              scene=dict(variant=env.cfg.scene_variant,
                         toy=objects.TOYS[int(info["toy"][b])].name,
                         bowl=objects.BOWLS[int(info["bowl"][b])].name,
                         toy_pose=info["toy_pose"][b].tolist(),
                         bowl_pose=info["bowl_pose"][b].tolist(),
                         mount_pos=info["mount"][b].tolist()))


def main(argv):
  del argv
  F = flags.FLAGS
  cfg = F.config
  if F.out is None:
    raise app.UsageError("--out is required")
  out = pathlib.Path(F.out)
  if F.embodiment == "hand":  # app.run exits with what main returns: nothing, status 0
    collect_hand(cfg, out, F.episodes)
  else:
    collect_robot(cfg, out, F.episodes)


def collect_robot(cfg, out: pathlib.Path, episodes: int, collector=None) -> list[int]:
  """Robot episodes 0..episodes-1 of the config's task into `out` (ALOHA HDF5 + calibration.json)
  -> the ids collected now. Episodes already under their final names are kept; what an interrupted
  run left (`*.tmp`) is removed first. A folder collected with other settings (collection.json:
  experiments/collection_settings.py) is refused, naming the fields. An episode's content depends
  on (seed, id) alone, so a resumed collection holds what an uninterrupted one would. `collector`:
  a RobotCollector of `cfg` to reuse (one is built otherwise)."""
  collection_settings.check(out, cfg, "robot", write=True)
  for stale in out.glob("*.tmp"):
    stale.unlink()
  todo = [i for i in range(episodes) if not (out / f"episode_{i:06d}.hdf5").exists()]
  collector = collector or RobotCollector(cfg)
  hdf5_writer.write_json_atomic(out / "calibration.json",
                                rig_calibration(collector.env, tuple(cfg.collect.head_hw)))
  run_batches(collector, todo, out, cfg.seed, int(cfg.collect.batch), "episodes")
  return todo


def run_batches(collector, todo, out: pathlib.Path, seed: int, batch: int, what: str) -> None:
  """Collects episode ids `todo` in compiled batches of `batch` with a progress bar (robot or
  human collector: `devices` and `collect(ids, out, seed, n_real, bar) -> points`); a batch is
  rounded up to a multiple of the collector's device count."""
  devices = collector.devices
  if batch % devices:
    rounded = -(-batch // devices) * devices
    print(f"batch {batch} -> {rounded}: a multiple of the {devices} devices it is split over "
          "(the extra episodes are simulated as padding, not written)", flush=True)
    batch = rounded
  print(f"{len(todo)} {what} to collect into {out} (batch {batch}, {devices} "
        f"{jax.devices()[0].platform} device{'s' if devices > 1 else ''})", flush=True)
  cpu_runtime.warn_large_batch(batch, f"collect ({what})")
  t0 = time.time()
  points = []
  with tqdm(total=len(todo), unit="ep", dynamic_ncols=True, bar_format=_BAR) as bar:
    for start in range(0, len(todo), batch):
      ids = todo[start:start + batch]
      # Pad a short last batch to the compiled size; padded episodes are simulated, not written.
      pad = ids + [10**8 + k for k in range(batch - len(ids))]
      points += collector.collect(pad, out, seed, n_real=len(ids), bar=bar)
      bar.set_postfix(points=f"{np.mean(points):.2f}")
  if todo:
    wall = time.time() - t0
    print(f"collected {len(todo)} {what} in {wall:.0f} s ({60 * len(todo) / wall:.1f}/min); "
          f"points mean {np.mean(points):.2f}, min {min(points)}, max {max(points)}")


def collect_hand(cfg, out: pathlib.Path, episodes: int, collector=None) -> list[int]:
  """Human recordings (experiments/human_recorder.py) of the config's task (bowl, laundry or
  groceries) for episodes 0..episodes-1 into `out` -> the ids recorded now. A recording counts as
  complete once its trajectory is written (the last file); what an interrupted run left of the
  others is removed first; a folder recorded with other settings is refused (collection.json).
  `collector`: a HumanCollector of `cfg` to reuse."""
  from experiments import human_recorder  # noqa: PLC0415 (the robot path does not need it)
  collection_settings.check(out, cfg, "hand", write=True)
  todo = [i for i in range(episodes) if not human_recorder.is_complete(out, i)]
  for i in todo:
    human_recorder.remove_partial(out, i)
  collector = collector or human_recorder.HumanCollector(cfg)
  run_batches(collector, todo, out, cfg.seed, int(cfg.collect.hand.batch), "human recordings")
  return todo


if __name__ == "__main__":
  define_flags()
  sys.argv = config_loading.resolve_argv(sys.argv)
  app.run(main)
