"""MPS SLAM trajectories: closed_loop_trajectory.csv and open_loop_trajectory.csv.

Official columns (Project Aria MPS docs, "MPS output - Trajectory"):

closed loop: graph_uid, tracking_timestamp_us, utc_timestamp_ns,
  {tx,ty,tz,qx,qy,qz,qw}_world_device          T_world_device, meters / unit quaternion
  device_linear_velocity_{x,y,z}_device        m/s, in the device frame
  angular_velocity_{x,y,z}_device              rad/s, in the device frame
  gravity_{x,y,z}_world                        m/s^2 in the world frame (MPS: always [0, 0, -9.81])
  quality_score                                0..1, higher is better
open loop: tracking_timestamp_us, utc_timestamp_ns, session_uid, {tx..qw}_odometry_device,
  device_linear_velocity_{x,y,z}_odometry (in the odometry frame), angular_velocity_{x,y,z}_device,
  gravity_{x,y,z}_odometry, quality_score.

tracking_timestamp_us is the Aria device clock (the clock of VRS capture timestamps, in us);
utc_timestamp_ns is wall-clock UTC, -1 where unavailable. Poses come at IMU rate (~1 kHz).
Extra columns (the ECEF pose of `closed_loop_trajectory_geo_available.csv`) are ignored.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import uuid

import numpy as np

from data_pipelines.aria import csv_table
from data_pipelines.aria import rotations
from data_pipelines.aria.errors import RecordingError

CLOSED_LOOP, OPEN_LOOP = "closed_loop", "open_loop"
GRAVITY_WORLD = (0.0, 0.0, -9.81)
# Reproducible world-frame id for generated recordings (MPS writes a random UUID per map).
DEFAULT_GRAPH_UID = str(uuid.uuid5(uuid.NAMESPACE_URL, "egomimic-jax/simulated-world"))


@dataclasses.dataclass(frozen=True)
class _Layout:
  uid: str
  pose: str
  velocity: str
  gravity: str

  def pose_columns(self):
    return [f"{c}_{self.pose}_device" for c in ("tx", "ty", "tz", "qx", "qy", "qz", "qw")]

  def velocity_columns(self):
    return [f"device_linear_velocity_{a}_{self.velocity}" for a in "xyz"]

  def gravity_columns(self):
    return [f"gravity_{a}_{self.gravity}" for a in "xyz"]


_LAYOUTS = {CLOSED_LOOP: _Layout("graph_uid", "world", "device", "world"),
            OPEN_LOOP: _Layout("session_uid", "odometry", "odometry", "odometry")}
_ANGULAR = [f"angular_velocity_{a}_device" for a in "xyz"]


@dataclasses.dataclass(frozen=True)
class Trajectory:
  """Device poses over time, one row per MPS sample.

  For an open-loop trajectory "world" is the odometry frame and `device_linear_velocity` is in that
  frame; for a closed-loop one it is in the device frame (see `velocity_frame`).

  Attributes:
    tracking_timestamp_us: (N,) int64, device clock, strictly increasing.
    T_world_device: (N, 4, 4) float64, maps device-frame points to the world frame, meters.
    device_linear_velocity: (N, 3) m/s.
    angular_velocity_device: (N, 3) rad/s in the device frame.
    gravity_world: (N, 3) m/s^2 in the world frame.
    quality_score: (N,) in [0, 1].
    utc_timestamp_ns: (N,) int64, -1 where unavailable.
    frame_uid: (N,) str, graph_uid (closed loop) or session_uid (open loop).
    kind: CLOSED_LOOP or OPEN_LOOP.
  """
  tracking_timestamp_us: np.ndarray
  T_world_device: np.ndarray
  device_linear_velocity: np.ndarray
  angular_velocity_device: np.ndarray
  gravity_world: np.ndarray
  quality_score: np.ndarray
  utc_timestamp_ns: np.ndarray
  frame_uid: np.ndarray
  kind: str = CLOSED_LOOP

  def __len__(self) -> int:
    return len(self.tracking_timestamp_us)

  @property
  def velocity_frame(self) -> str:
    return "device" if self.kind == CLOSED_LOOP else "world"

  @property
  def quat_xyzw_world_device(self) -> np.ndarray:
    """(N, 4) rotation of T_world_device as (qx, qy, qz, qw), qw >= 0."""
    return rotations.mat_to_quat_xyzw(self.T_world_device[:, :3, :3])


def read_closed_loop_trajectory(path: str | os.PathLike) -> Trajectory:
  """Reads closed_loop_trajectory.csv (any MPS version; extra columns ignored)."""
  return _read(path, CLOSED_LOOP)


def read_open_loop_trajectory(path: str | os.PathLike) -> Trajectory:
  """Reads open_loop_trajectory.csv."""
  return _read(path, OPEN_LOOP)


def _read(path, kind) -> Trajectory:
  lay = _LAYOUTS[kind]
  pose = lay.pose_columns()
  required = (["tracking_timestamp_us"] + pose + lay.velocity_columns() + _ANGULAR
              + lay.gravity_columns())
  optional = [lay.uid, "utc_timestamp_ns", "quality_score"]
  cols = csv_table.read_columns(path, required, optional, ints=("tracking_timestamp_us",
                                "utc_timestamp_ns"), strings=(lay.uid,))
  t = cols["tracking_timestamp_us"]
  csv_table.check_strictly_increasing(path, "tracking_timestamp_us", t)
  n = len(t)

  def stack(names):  # (N, len(names))
    return np.stack([cols[c] for c in names], -1)

  p = stack(pose)
  q = p[:, 3:]
  norm = np.linalg.norm(q, axis=-1)
  bad = np.flatnonzero(~np.isfinite(p).all(-1) | (np.abs(norm - 1) > 1e-3))
  if bad.size:
    k = int(bad[0])
    raise RecordingError(path, f"columns {pose[0]}..{pose[-1]} line {k + 2}",
                         "a finite translation and a unit quaternion (qx, qy, qz, qw)",
                         f"{p[k].tolist()}")
  T = rotations.make_T(rotations.quat_xyzw_to_mat(q), p[:, :3])
  return Trajectory(
      tracking_timestamp_us=t,
      T_world_device=T,
      device_linear_velocity=stack(lay.velocity_columns()),
      angular_velocity_device=stack(_ANGULAR),
      gravity_world=stack(lay.gravity_columns()),
      quality_score=cols.get("quality_score", np.ones(n)),
      utc_timestamp_ns=cols.get("utc_timestamp_ns", np.full(n, -1, np.int64)),
      frame_uid=cols.get(lay.uid, np.full(n, "", dtype=str)),
      kind=kind)


def write_trajectory(path: str | os.PathLike, traj: Trajectory) -> pathlib.Path:
  """Writes `traj` with every official column of its kind, in MPS's column order and precision.

  Translations, velocities and gravity get 6 decimals (1 um, 1 um/s), quaternions 9, as MPS
  writes them. The file appears under `path` only once complete.
  """
  lay = _LAYOUTS[traj.kind]
  n = len(traj)
  q = traj.quat_xyzw_world_device
  pose = lay.pose_columns()
  pose_cols = [(c, traj.T_world_device[:, i, 3], "%.6f") for i, c in enumerate(pose[:3])]
  pose_cols += [(c, q[:, i], "%.9f") for i, c in enumerate(pose[3:])]

  def vec(names, a):
    return [(c, a[:, i], "%.6f") for i, c in enumerate(names)]

  uid = (lay.uid, np.broadcast_to(np.asarray(traj.frame_uid, dtype=str), (n,)), "%s")
  times = [("tracking_timestamp_us", traj.tracking_timestamp_us, "%d"),
           ("utc_timestamp_ns", traj.utc_timestamp_ns, "%d")]
  head = [uid] + times if traj.kind == CLOSED_LOOP else times + [uid]
  columns = (head + pose_cols + vec(lay.velocity_columns(), traj.device_linear_velocity)
             + vec(_ANGULAR, traj.angular_velocity_device)
             + vec(lay.gravity_columns(), traj.gravity_world)
             + [("quality_score", traj.quality_score, "%.6g")])
  return csv_table.write_columns(path, columns)


def trajectory_from_poses(tracking_timestamp_us: np.ndarray, T_world_device: np.ndarray, *,
                          graph_uid: str = DEFAULT_GRAPH_UID, utc_start_ns: int | None = None,
                          quality_score: float | np.ndarray = 1.0) -> Trajectory:
  """A closed-loop Trajectory with every column filled from poses alone.

  Velocities are central finite differences (one-sided at the ends): the linear velocity of the
  device origin and the angular velocity, both expressed in the device frame, as MPS reports them.
  Gravity is MPS's fixed [0, 0, -9.81] in a z-up world.

  Args:
    tracking_timestamp_us: (N,) int, device clock, strictly increasing, N >= 2.
    T_world_device: (N, 4, 4).
    graph_uid: world-frame id written in every row.
    utc_start_ns: UTC of the first sample; utc_timestamp_ns is -1 (unavailable) when None.
    quality_score: scalar or (N,).
  """
  t_us = np.asarray(tracking_timestamp_us, np.int64)
  T = np.asarray(T_world_device, np.float64)
  if t_us.ndim != 1 or len(t_us) < 2 or T.shape != (len(t_us), 4, 4):
    raise ValueError(f"need (N,) timestamps and (N, 4, 4) poses with N >= 2, got {t_us.shape}, "
                     f"{T.shape}")
  if np.any(np.diff(t_us) <= 0):
    raise ValueError("tracking_timestamp_us must be strictly increasing")
  n = len(t_us)
  t = (t_us - t_us[0]) * 1e-6
  R = T[:, :3, :3]
  lo = np.concatenate([[0], np.arange(n - 2), [n - 2]])
  hi = np.concatenate([[1], np.arange(2, n), [n - 1]])
  dt = (t[hi] - t[lo])[:, None]
  v_world = (T[hi, :3, 3] - T[lo, :3, 3]) / dt
  v_device = np.einsum("nji,nj->ni", R, v_world)
  # R_lo^T R_hi is the body-frame rotation over [t_lo, t_hi]; expressed in the frame at t_lo, which
  # differs from the frame at t by O(dt) -- negligible at IMU rate.
  w_device = rotations.rot_log(np.einsum("nji,njk->nik", R[lo], R[hi])) / dt
  utc = (np.full(n, -1, np.int64) if utc_start_ns is None
         else int(utc_start_ns) + (t_us - t_us[0]) * 1000)
  return Trajectory(
      tracking_timestamp_us=t_us, T_world_device=T, device_linear_velocity=v_device,
      angular_velocity_device=w_device, gravity_world=np.tile(GRAVITY_WORLD, (n, 1)),
      quality_score=np.broadcast_to(np.asarray(quality_score, np.float64), (n,)).copy(),
      utc_timestamp_ns=utc, frame_uid=np.full(n, graph_uid), kind=CLOSED_LOOP)
