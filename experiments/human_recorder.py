"""Recording the simulated human as a person wearing Aria glasses would hand it in.

Per episode `<name>` (= episode_%06d) under the output folder (data_pipelines/aria/recording.py):
  <name>.mp4 + <name>_rgb_timestamps.csv   raw (sideways) fisheye RGB at 30 fps, device clock
  <name>_device_calibration.json          camera-rgb: Fisheye624 intrinsics and T_device_rgb
  mps_<name>_vrs/slam/closed_loop_trajectory.csv        T_world_device at 120 Hz, every column
  mps_<name>_vrs/hand_tracking/wrist_and_palm_poses.csv v2 (with normals), 30 Hz, device frame
  mps_<name>_vrs/hand_tracking/hand_tracking_results.csv 21 landmarks + wrist pose, 30 Hz
  <name>_episode.json                     simulator's record: task, seed, scene, points, times
The task is the config's (`cfg.task`: bowl, laundry or groceries); each has its simulated person
(sim/human_expert.py, human_laundry_expert.py, human_groceries_expert.py) and the same files.
The closed-loop trajectory is written last: a recording with it is complete (a rerun skips it).

Hand tracking as MPS reports it: each hand's points carry tracking noise (a slowly varying offset
per hand plus per-point jitter); a hand whose palm is outside the lens's image circle (or behind
the camera), and short random dropouts, is written as confidence -1 with zeros.

Clock: the device clock starts at 1 s; control step j is at round(j * 1e9 / 120) ns, frame k at
control step 4k (30 fps). MPS files are in microseconds.
"""

from __future__ import annotations

import json
import pathlib
import shutil

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec as P

from data_pipelines.aria import rotations, synthetic
from egomimic_jax.atomic_file import write_text_atomic
from data_pipelines.aria.calibration import write_device_calibration
from data_pipelines.aria.hand_tracking_results import (HandTrackingResults, WRIST_LANDMARK,
                                                       write_hand_tracking_results, PALM_LANDMARK)
from data_pipelines.aria.recording_writer import recording_layout
from data_pipelines.aria.rgb_video import RgbVideoWriter
from data_pipelines.aria.trajectory import trajectory_from_poses, write_trajectory
from data_pipelines.aria.wrist_and_palm import WristAndPalmPoses, write_wrist_and_palm_poses
from egomimic_jax import geometry, repeatable
from egomimic_jax.sim import (aria_camera, cameras, garment, human_env, human_expert,
                              human_groceries_env, human_groceries_expert, human_laundry_env,
                              human_laundry_expert, objects, render)
from egomimic_jax.train import sharding
from experiments import collection_settings, write_pool

T0_NS = 1_000_000_000
FRAME_EVERY = 4  # control steps (120 Hz) per RGB frame (30 fps)


def episode_name(i: int) -> str:
  return f"episode_{i:06d}"


def episode_keys(seed: int, ids) -> jax.Array:
  """(len(ids),) the keys the recorder starts episodes `ids` of collection seed `seed` from."""
  return jnp.stack([jax.random.fold_in(jax.random.key(seed + 7919), i) for i in ids])


def chunk_steps(chunk_s: float, episode_s: float, control_hz: float) -> int:
  """Control steps per device->host transfer: the longest block of whole RGB frames, at most
  chunk_s, that divides the episode (a 7.5 s Laundry recording with chunk_s 5 goes in 2.5 s
  blocks)."""
  steps = int(round(episode_s * control_hz))
  most = int(round(chunk_s * control_hz))
  fits = [n for n in range(FRAME_EVERY, most + 1, FRAME_EVERY) if steps % n == 0]
  if not fits:
    raise ValueError(f"collect.hand.chunk_s={chunk_s}: no block of whole 1/30 s frames up to it "
                     f"divides the episode's {episode_s} s")
  return fits[-1]


def human_world(cfg):
  """(env, expert) of the simulated person doing the config's task (collect.hand's episode length
  and scene variant)."""
  h = cfg.collect.hand
  common = dict(episode_s=float(h.episode_s), scene_variant=h.scene_variant)
  if cfg.task == "bowl":
    env = human_env.make(human_env.HumanEnvConfig(**common))
    return env, human_expert.HumanExpert(env)
  if cfg.task == "laundry":
    env = human_laundry_env.make(human_laundry_env.HumanLaundryConfig(
        shirt_colors=cfg.env.get("shirt_colors", "train"), **common))
    return env, human_laundry_expert.HumanLaundryExpert(env)
  if cfg.task == "groceries":
    env = human_groceries_env.make(human_groceries_env.HumanGroceriesConfig(**common))
    return env, human_groceries_expert.HumanGroceriesExpert(env)
  raise ValueError(f"config task {cfg.task!r}: expected 'bowl', 'laundry' or 'groceries'")


def is_complete(out: pathlib.Path, i: int) -> bool:
  return recording_layout(out, episode_name(i)).closed_loop_trajectory.is_file()


def write_video_chunk(writers, rgb, t_ns, pool=None) -> None:
  """Appends a chunk's frames to each episode's video: rgb (B', F, H, W, 3) uint8 and device
  times t_ns (B', F) for the first len(writers) <= B' episodes (the rest are padding). One
  episode per thread of `pool` (write_pool.for_each); each video gets its frames in order."""
  def one(b):
    for k in range(rgb.shape[1]):
      writers[b].write(rgb[b, k], int(t_ns[b, k]))
  write_pool.for_each(pool, one, range(len(writers)))


class HumanCollector:
  """Batched simulation and recording of human episodes (config: the task and collect.hand), the
  batch split over the mesh's data axis as RobotCollector's."""

  def __init__(self, cfg, mesh=None):
    self.cfg = cfg
    self.mesh = sharding.make_mesh() if mesh is None else mesh
    h = cfg.collect.hand
    self.env, self.expert = human_world(cfg)
    self.calib = synthetic.aria_rgb_calibration(int(h.rgb_size))
    self.T_device_rgb = np.asarray(self.calib.T_device_camera, np.float64)
    size = int(h.rgb_size)
    self.fisheye = aria_camera.fisheye_rays(self.calib.params, size, size, self.calib.valid_radius)
    self.rm = render.build(self.env.mj_model, size, size)
    self.chunk = chunk_steps(h.chunk_s, h.episode_s, self.env.cfg.control_hz)
    # The batch split over the mesh's data axis (a multiple of its devices), each device
    # simulating and rendering its own episodes.
    data = sharding.data_sharding(self.mesh)
    det = collection_settings.deterministic(cfg)  # the same files from run to run
    self._init = repeatable.jit(jax.vmap(self._init_one), det, in_shardings=data,
                                out_shardings=data)
    self._sim = repeatable.jit(jax.vmap(self._chunk_one), det, donate_argnums=0,
                               out_shardings=data)
    # The frames in a program of their own, `render_chunk` at a time, per device (as the robot
    # collector's cameras). One H100 compiles one 512x512 frame per map step in seconds and had
    # not compiled two, nor the frames inside the simulation's program, in minutes (2026-12-24).
    self.render_chunk = int(h.render_chunk)
    spec = P(sharding.DATA_AXIS)
    self._render = repeatable.jit(jax.shard_map(self._render_frames, mesh=self.mesh,
                                                in_specs=spec, out_specs=spec), det)
    self.pool = write_pool.from_config(cfg)  # the videos' encoders, one episode per thread

  @property
  def devices(self) -> int:
    return self.mesh.devices.size

  def _init_one(self, key):
    return self.expert.start(key)

  def _chunk_one(self, carry):
    """One episode's chunk: chunk // FRAME_EVERY frames, each frame's FRAME_EVERY control steps a
    scan of their own (unrolled, the program compiled in 36 s instead of 11.5 s on one H100)."""
    env, expert = self.env, self.expert

    def control_step(c, _):
      s, x = c
      x, a, T_up = expert.act(x, s)
      return (env.step(s, a), x), aria_camera.T_world_rgb_from_upright(T_up)

    def frame_block(c, _):
      s, x = c
      obs0 = env.observe(s)
      pose = dict(geom_xpos=s.data.geom_xpos, geom_xmat=s.data.geom_xmat)
      (s, x), heads = jax.lax.scan(control_step, (s, x), None, length=FRAME_EVERY)
      out = dict(frame=dict(pose, T_world_rgb=heads[0]), T_world_rgb=heads,
                 landmarks=obs0["landmarks"], T_world_wrist=obs0["T_world_wrist"],
                 t=s.t - FRAME_EVERY)
      return (s, x), out

    return jax.lax.scan(frame_block, carry, None, length=self.chunk // FRAME_EVERY)

  def _render_frames(self, frame, fields, light):
    """The fisheye RGB frames (B, F, H, W, 3) uint8 of a chunk: frame's leaves (B, F, ...) (the
    geoms' world poses and T_world_rgb at each frame), fields {"geom_size", "geom_rgba"} and light
    (B, ...) per episode; `render_chunk` frames at a time (cameras.map_frames), each gathering its
    episode's fields and light."""

    def one(f, episode):
      fl, li = episode
      geoms = render.Geoms(xpos=f["geom_xpos"], xmat=f["geom_xmat"], size=fl["geom_size"],
                           rgba=fl["geom_rgba"])
      return aria_camera.render_fisheye(self.rm, self.fisheye, geoms, f["T_world_rgb"], li)[0]

    return cameras.map_frames(one, frame, (fields, light), self.render_chunk)

  def _run(self, carry, scene):
    """One chunk of the batch: (carry, rec), rec's frames rendered (rec["rgb"]); scene: the
    episodes' (fields, light), copied out of the carry that the simulation's program donates."""
    carry, rec = self._sim(carry)
    rec["rgb"] = self._render(rec.pop("frame"), *scene)
    return carry, rec

  # ---- host side -------------------------------------------------------------------------------
  def collect(self, ids, out: pathlib.Path, seed: int, n_real: int | None = None, bar=None,
              tracks_out: list | None = None):
    """Simulates episodes `ids` as one batch; writes the first `n_real` -> their points.

    tracks_out: a list that receives, per written episode, the simulator's own noise-free tracks
    (T_world_rgb (T, 4, 4) per control step, landmarks (F, 2, 21, 3) world, T_world_wrist
    (F, 2, 4, 4), frame_step (F,)), to check the files against.
    """
    n_real = len(ids) if n_real is None else n_real
    env = self.env
    keys = episode_keys(seed, ids)
    carry = self._init(keys)
    scene_info = jax.device_get(_scene_info(env, carry[0]))
    snap = cameras.snapshot(carry[0])
    scene = jax.tree.map(lambda v: v.copy(), (snap.fields, snap.light))  # _sim donates the carry
    names = [episode_name(i) for i in ids[:n_real]]
    layouts = [recording_layout(out, n) for n in names]
    writers = [RgbVideoWriter(l.video, fps=30.0) for l in layouts]
    for w in writers:
      w.__enter__()
    tracks = [dict(T_world_rgb=[], landmarks=[], T_world_wrist=[], frame_step=[]) for _ in names]
    n_chunks = env.cfg.episode_steps // self.chunk
    try:
      pending = self._run(carry, scene)
      for k in range(n_chunks):
        carry, rec = pending
        if k + 1 < n_chunks:  # dispatched before this chunk is written: the two overlap
          pending = self._run(carry, scene)
        rec = jax.device_get(rec)
        frame_ns = T0_NS + np.round(rec["t"] * 1e9 / env.cfg.control_hz).astype(np.int64)
        write_video_chunk(writers, rec["rgb"], frame_ns, self.pool)
        for b, tr in enumerate(tracks):
          tr["T_world_rgb"].append(rec["T_world_rgb"][b].reshape(-1, 4, 4))
          tr["landmarks"].append(rec["landmarks"][b])
          tr["T_world_wrist"].append(rec["T_world_wrist"][b])
          tr["frame_step"].append(rec["t"][b])
        if bar is not None:
          bar.n = min(bar.total, round(bar.n + n_real / n_chunks, 6))
          bar.refresh()
      for w in writers:
        w.__exit__(None, None, None)
    except BaseException as e:
      for w in writers:
        w.__exit__(type(e), e, None)
      raise
    s, x = jax.device_get(carry)
    points = []
    for b, (i, lay) in enumerate(zip(ids[:n_real], layouts)):
      tr = {k: np.concatenate(v) for k, v in tracks[b].items()}
      if tracks_out is not None:
        tracks_out.append(tr)
      rng = np.random.default_rng([seed, i])
      self._write_mps(lay, tr, rng)
      pts = int(s.task.points[b])
      points.append(pts)
      h = self.cfg.collect.hand
      meta = dict(
          sim=True, embodiment="hand", task=self.cfg.task, episode=int(i), seed=int(seed),
          control_hz=float(env.cfg.control_hz), rgb_fps=30.0, episode_s=float(env.cfg.episode_s),
          collection_time_s=float(env.cfg.episode_s + h.reset_overhead_s), points=pts,
          blowup=bool(s.blowup[b]), **_task_meta(env, s, x, b, scene_info))
      write_text_atomic(lay.video.parent / f"{lay.name}_episode.json", json.dumps(meta, indent=1))
      # The trajectory last: its presence marks the recording complete.
      write_trajectory(lay.closed_loop_trajectory, self._trajectory(tr))
    return points

  def _trajectory(self, tr):
    T_world_device = tr["T_world_rgb"] @ np.linalg.inv(self.T_device_rgb)
    steps = np.arange(len(T_world_device))
    t_us = (T0_NS + np.round(steps * 1e9 / self.env.cfg.control_hz).astype(np.int64)) // 1000
    return trajectory_from_poses(t_us, T_world_device, utc_start_ns=1_765_000_000_000_000_000)

  def _write_mps(self, lay, tr, rng):
    """Hand tracking files at the RGB frame times, in the device frame, with noise and dropouts."""
    h = self.cfg.collect.hand
    steps = tr["frame_step"]
    T_world_device = tr["T_world_rgb"][steps] @ np.linalg.inv(self.T_device_rgb)  # (F, 4, 4)
    T_device_world = np.linalg.inv(T_world_device)
    n = len(steps)
    lm = tr["landmarks"].astype(np.float64)  # (F, 2, 21, 3) world
    # Noise: an AR(1) offset per hand (correlation time ~0.3 s) plus per-point jitter.
    offset = np.zeros((n, 2, 3))
    a = np.exp(-1 / (0.3 * 30))
    e = rng.normal(0, h.tracking_noise * np.sqrt(1 - a * a), (n, 2, 3))
    for k in range(n):
      offset[k] = (a * offset[k - 1] if k else 0) + e[k]
    lm_noisy = lm + offset[:, :, None] + rng.normal(0, h.tracking_noise / 2, lm.shape)
    lm_dev = (np.einsum("fij,fhlj->fhli", T_device_world[:, :3, :3], lm_noisy)
              + T_device_world[:, None, None, :3, 3])
    T_dev_wrist = T_device_world[:, None] @ tr["T_world_wrist"].astype(np.float64)
    T_dev_wrist[:, :, :3, 3] += np.einsum("fij,fhj->fhi", T_device_world[:, :3, :3], offset)
    # Visibility: the palm in front of the RGB camera and inside the image circle (with a margin).
    T_rgb_world = np.linalg.inv(tr["T_world_rgb"][steps])
    palm_rgb = np.einsum("fij,fhj->fhi", T_rgb_world[:, :3, :3], lm[:, :, PALM_LANDMARK]) \
        + T_rgb_world[:, None, :3, 3]
    uv = np.asarray(geometry.fisheye624_project(jnp.asarray(palm_rgb, jnp.float32),
                                                jnp.asarray(self.calib.params, jnp.float32)))
    r = np.linalg.norm(uv - self.calib.params[1:3], axis=-1)
    visible = (palm_rgb[..., 2] > 0.05) & (r < 0.92 * self.calib.valid_radius)
    drop = np.zeros((n, 2), bool)
    for hand in range(2):
      k = 0
      while k < n:
        if rng.random() < h.dropout_rate:
          drop[k:k + rng.integers(1, 6), hand] = True
          k += 6
        k += 1
    valid = visible & ~drop
    conf = np.where(valid, rng.uniform(0.6, 1.0, (n, 2)), -1.0)
    t_us = (T0_NS + np.round(steps * 1e9 / self.env.cfg.control_hz).astype(np.int64)) // 1000
    # Palm normal: out of the palm, i.e. against the hand frame's z (the back of the hand).
    normal = -T_dev_wrist[:, :, :3, 2]
    zero = lambda v: np.where(valid.reshape(n, 2, *([1] * (v.ndim - 2))), v, 0.0)
    T_dev_wrist = np.where(valid[..., None, None], T_dev_wrist, np.eye(4))
    write_wrist_and_palm_poses(lay.wrist_and_palm_poses, WristAndPalmPoses(
        t_us, conf, zero(lm_dev[:, :, WRIST_LANDMARK]), zero(lm_dev[:, :, PALM_LANDMARK]),
        zero(normal), zero(normal)))
    write_hand_tracking_results(lay.hand_tracking_results, HandTrackingResults(
        t_us, conf, zero(lm_dev), T_dev_wrist, zero(normal), zero(normal)))
    write_device_calibration(lay.device_calibration, [self.calib])


def _scene_info(env, s) -> dict:
  """Per-episode scene facts of a batch of reset states (device arrays)."""
  if isinstance(env, human_laundry_env.HumanLaundryEnv):
    return dict(color=s.color, layout=s.layout, rgb=s.fields["geom_rgba"][:, env.panel_geom[0], :3])
  if isinstance(env, human_groceries_env.HumanGroceriesEnv):
    return dict(bag_xy=s.bag_xy,
                pack_pose=s.data.qpos[:, np.concatenate([np.arange(q, q + 7)
                                                         for q in env.pack_qadr])])
  return dict(toy=s.toy, bowl=s.bowl, bowl_pose=s.data.qpos[:, env.bowl_qadr:env.bowl_qadr + 7],
              toy_pose=s.data.qpos[:, env.toy_qadr:env.toy_qadr + 7])


def _task_meta(env, s, x, b, info) -> dict:
  """The task's part of episode b's sidecar (host arrays of the final batch state)."""
  if isinstance(env, human_laundry_env.HumanLaundryEnv):
    return dict(stage_steps=s.task.stage_t[b].tolist(), tries=x.tries[b].tolist(),
                scene=dict(variant=env.cfg.scene_variant, shirt_colors=env.cfg.shirt_colors,
                           shirt_color=int(info["color"][b]), shirt_rgb=info["rgb"][b].tolist(),
                           shirt_layout=info["layout"][b].tolist(), panels=list(garment.PANELS)))
  if isinstance(env, human_groceries_env.HumanGroceriesEnv):
    return dict(opened=bool(s.task.opened[b]), packed=s.task.packed[b].tolist(),
                regrasps=int(x.regrasps[b]), repicks=int(x.repicks[b]),
                scene=dict(variant=env.cfg.scene_variant, bag_xy=info["bag_xy"][b].tolist(),
                           pack_pose=info["pack_pose"][b].reshape(-1, 7).tolist()))
  return dict(n_filled=int(s.task.n_filled[b]), n_emptied=int(s.task.n_emptied[b]),
              cycles=int(x.cycles[b]),
              scene=dict(variant=env.cfg.scene_variant,
                         toy=objects.TOYS[int(info["toy"][b])].name,
                         bowl=objects.BOWLS[int(info["bowl"][b])].name,
                         toy_pose=info["toy_pose"][b].tolist(),
                         bowl_pose=info["bowl_pose"][b].tolist()))


def remove_partial(out: pathlib.Path, i: int) -> None:
  """Removes what an interrupted run left of episode i (a recording without its trajectory)."""
  lay = recording_layout(out, episode_name(i))
  shutil.rmtree(lay.mps_dir, ignore_errors=True)
  for p in (lay.video, lay.rgb_timestamps, lay.device_calibration,
            lay.video.parent / f"{lay.name}_episode.json"):
    if p.exists():
      p.unlink()
