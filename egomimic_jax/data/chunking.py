"""Action chunks: the next 100 steps of a track, per observation step, for both embodiments.

Chunks are time-major, (T, 100, ...): row t is the chunk of observation step t, and step k of it
lies `horizon * k / 100` ahead (k = 0 is the current step). The robot's horizon is 4 s: every 2nd
action of the 50 Hz stream (25 Hz). The human's is 1 s (a person moves ~4x faster than the
teleoperated robot), resampled from tracks at whatever times they were measured.

Chunk steps past the end of the episode repeat its last value and are masked False, as are steps
where the source track is invalid, so every chunk has the same shape and losses ignore the fill.

Pose chunks are expressed in the head-camera frame of the *current* step t, for the whole chunk: the
policy predicts where the hands/grippers will go as seen from where it looks now. The robot's head
camera is fixed on the rig (`robot_action_chunks`); the human's moves with the head, so every future
hand point goes to world through the head pose at its own time and then into the camera at time t
(`hand_action_chunks`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from egomimic_jax.data import robot_pose, schema

CHUNK = schema.CHUNK
ROBOT_HORIZON_S = 4.0
HAND_HORIZON_S = 1.0
ROBOT_STRIDE = 2  # 50 Hz actions, 4 s over 100 chunk steps


def chunk_indices(num_steps: int, chunk: int = CHUNK, stride: int = ROBOT_STRIDE):
  """Source indices of every chunk of a fixed-rate track.

  Returns:
    index (T, chunk) int64: t + stride * k, clamped to T - 1 (the last value repeats);
    valid (T, chunk) bool: the unclamped index is inside the episode.
  """
  raw = np.arange(num_steps)[:, None] + stride * np.arange(chunk)[None, :]
  return np.minimum(raw, num_steps - 1), raw < num_steps


def gather_chunks(values, chunk: int = CHUNK, stride: int = ROBOT_STRIDE):
  """(T, ...) fixed-rate track -> chunks (T, chunk, ...), valid (T, chunk) (see chunk_indices)."""
  values = np.asarray(values)
  index, valid = chunk_indices(len(values), chunk, stride)
  return values[index], valid


def to_current_frame(points_world, T_cam_world):
  """Expresses each chunk in the camera frame of its own observation step.

  Args:
    points_world: (T, K, ..., 3) chunk points in a fixed (world) frame.
    T_cam_world: (T, 4, 4) world -> camera at each observation step, or (4, 4) for a camera that
      does not move in that frame.
  Returns:
    (T, K, ..., 3) same dtype: out[t, k] = T_cam_world[t] @ points_world[t, k].
  """
  p = np.asarray(points_world)
  T = np.asarray(T_cam_world, np.float64)
  if T.ndim == 2:
    T = np.broadcast_to(T, (p.shape[0], 4, 4))
  ones = (1,) * (p.ndim - 2)  # every chunk step and point of row t shares step t's transform
  R = T[:, :3, :3].reshape((len(T),) + ones + (3, 3))
  t = T[:, :3, 3].reshape((len(T),) + ones + (3,))
  return (np.einsum("...ij,...j->...i", R, p) + t).astype(p.dtype)


def resample_chunks(t_ns, values, query_ns, horizon_s: float, chunk: int = CHUNK, valid=None,
                    max_gap_ns: int | None = None):
  """Chunks of `chunk` evenly spaced steps over `horizon_s`, linearly interpolated from a track.

  Step k of chunk t is at query_ns[t] + round(horizon_s * 1e9 * k / chunk). A step is valid when it
  lies within [t_ns[0], t_ns[-1]], the samples it is interpolated from are valid (a sample with zero
  weight does not count) and, with `max_gap_ns`, at most that far apart. Invalid steps hold the
  clamped interpolation (the last sample past the end).

  Args:
    t_ns: (N,) strictly increasing int sample times (ns).
    values: (N, ...) float track, e.g. (N, 2, 3) hand positions.
    query_ns: (T,) int observation times (ns, same clock).
    valid: None (all valid) or (N, ...) bool over a leading part of values' axes, e.g. (N, 2).
  Returns:
    chunks (T, chunk, ...) float (values' float dtype) and valid (T, chunk, ...) bool.
  """
  t_ns = np.asarray(t_ns, np.int64)
  values = np.asarray(values)
  out_dtype = values.dtype if values.dtype.kind == "f" else np.float64
  offsets = np.round(horizon_s * 1e9 * np.arange(chunk) / chunk).astype(np.int64)
  q = np.asarray(query_ns, np.int64)[:, None] + offsets[None, :]  # (T, chunk)
  src_valid = np.ones(len(t_ns), bool) if valid is None else np.asarray(valid, bool)
  vshape = src_valid.shape[1:]
  if len(t_ns) == 1:
    lo = hi = np.zeros(q.shape, np.int64)
    alpha = np.zeros(q.shape)
  else:
    hi = np.clip(np.searchsorted(t_ns, q, side="right"), 1, len(t_ns) - 1)
    lo = hi - 1
    span = (t_ns[hi] - t_ns[lo]).astype(np.float64)
    alpha = np.clip((q - t_ns[lo]) / span, 0.0, 1.0)
  inside = (q >= t_ns[0]) & (q <= t_ns[-1])
  if max_gap_ns is not None:
    inside &= (alpha == 0) | (alpha == 1) | (t_ns[hi] - t_ns[lo] <= max_gap_ns)
  a_v = alpha.reshape(alpha.shape + (1,) * len(vshape))
  ok = (((a_v == 1) | src_valid[lo]) & ((a_v == 0) | src_valid[hi])
        & inside.reshape(inside.shape + (1,) * len(vshape)))
  a = alpha.reshape(alpha.shape + (1,) * (values.ndim - 1))
  chunks = (1 - a) * values[lo].astype(np.float64) + a * values[hi].astype(np.float64)
  return chunks.astype(out_dtype), ok


class RobotChunks(NamedTuple):
  """Robot action chunks, leading axis T (observation steps), chunk axis 100 at 25 Hz.

  pose: (T, 100, 6) float32 left, right xyz of the commanded TCPs (m), head-camera frame of step t.
  joints: (T, 100, 14) float32 commanded joints (schema.JOINT_DIM layout).
  pose_mask: (T, 100, 2) bool per arm (schema's pose_mask). joint_mask: (T, 100) bool.
  """
  pose: np.ndarray
  joints: np.ndarray
  pose_mask: np.ndarray
  joint_mask: np.ndarray


def robot_action_chunks(action, T_camera_base, chunk: int = CHUNK, stride: int = ROBOT_STRIDE,
                        T_cam_rig=None) -> RobotChunks:
  """Pose and joint chunks from the commanded joints (/action, (T, 14)) of one episode.

  The poses are FK of the commands, not of the measured joints: the chunk is what the policy is
  asked to output. T_camera_base (2, 4, 4) puts the bases in the head-camera frame of the
  calibration, which serves as the rig's fixed frame; the head camera is mounted on the rig, so
  `T_cam_rig` (the per-step (T, 4, 4) pose of the camera against that frame) is the identity unless
  given.
  """
  action = np.asarray(action, np.float32)
  joints, valid = gather_chunks(action, chunk, stride)
  tcp_rig = robot_pose.tcp_in_camera(action, T_camera_base)  # (T, 2, 3)
  points, _ = gather_chunks(tcp_rig, chunk, stride)  # (T, chunk, 2, 3)
  if T_cam_rig is not None:
    points = to_current_frame(points, T_cam_rig)
  return RobotChunks(pose=points.reshape(points.shape[:2] + (6,)).astype(np.float32),
                     joints=joints, pose_mask=np.repeat(valid[..., None], 2, -1), joint_mask=valid)


class HandChunks(NamedTuple):
  """Hand action chunks, leading axis T (observation frames), chunk axis 100 over 1 s.

  pose: (T, 100, 6) float32 left, right xyz of the tracked hand points (m), camera frame of frame
  t; 0 at invalid steps. pose_mask: (T, 100, 2) bool per hand (schema's pose_mask).
  """
  pose: np.ndarray
  pose_mask: np.ndarray


def hand_action_chunks(t_ns, points_world, valid, query_ns, T_cam_world,
                       horizon_s: float = HAND_HORIZON_S, chunk: int = CHUNK,
                       max_gap_ns: int | None = None) -> HandChunks:
  """Pose chunks of both hands from their tracks in a fixed (world) frame.

  Args:
    t_ns: (N,) strictly increasing sample times of the hand track (ns).
    points_world: (N, 2, 3) per hand (left, right) world positions; valid (N, 2) bool.
    query_ns: (T,) observation frame times; T_cam_world: (T, 4, 4) world -> camera at each frame.
    max_gap_ns: invalidate steps interpolated between samples further apart (see resample_chunks).
  Step k of chunk t is the hand's world position at query_ns[t] + horizon_s * k / chunk (linear
  between samples) seen from the camera at frame t: a hand that stays still in the world has a
  constant chunk whatever the head does. Steps past the track's end, or between samples where the
  hand is untracked, are masked and 0.
  """
  points, ok = resample_chunks(t_ns, points_world, query_ns, horizon_s, chunk, valid=valid,
                               max_gap_ns=max_gap_ns)  # (T, chunk, 2, 3) world, (T, chunk, 2)
  cam = to_current_frame(np.asarray(points, np.float64), T_cam_world)
  cam = np.where(ok[..., None], cam, 0.0)
  return HandChunks(pose=cam.reshape(cam.shape[:2] + (6,)).astype(np.float32), pose_mask=ok)
