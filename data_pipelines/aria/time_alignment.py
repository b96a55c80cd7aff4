"""Bringing MPS streams to RGB frame times, and hand points into the world and camera frames.

All streams share the Aria device clock: trajectories and hands carry tracking_timestamp_us, RGB
frames capture_timestamp_ns (= us * 1000). Queries here are in integer ns (frame times); results
carry a validity mask instead of silently extrapolating.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from data_pipelines.aria import rotations
from data_pipelines.aria.hand_tracking_results import HandTrackingResults
from data_pipelines.aria.trajectory import Trajectory
from data_pipelines.aria.wrist_and_palm import WristAndPalmPoses


def _bracket(t_ns: np.ndarray, query_ns: np.ndarray):
  """Left/right sample indices around each query (clamped) and the fraction between them."""
  hi = np.clip(np.searchsorted(t_ns, query_ns, side="right"), 1, len(t_ns) - 1)
  lo = hi - 1
  span = (t_ns[hi] - t_ns[lo]).astype(np.float64)
  alpha = np.clip((query_ns - t_ns[lo]) / np.where(span > 0, span, 1.0), 0.0, 1.0)
  return lo, hi, alpha


def interpolate_T(t_ns: np.ndarray, T: np.ndarray, query_ns: np.ndarray,
                  max_gap_ns: int | None = None) -> tuple[np.ndarray, np.ndarray]:
  """Rigid transforms (N, 4, 4) sampled at (N,) increasing ns, evaluated at (M,) query times.

  Translation is interpolated linearly, rotation by slerp. Queries outside [t_0, t_N-1], or between
  samples more than `max_gap_ns` apart, get the nearest end pose and inside = False.

  Returns:
    T_query (M, 4, 4) and inside (M,) bool.
  """
  t_ns = np.asarray(t_ns, np.int64)
  query_ns = np.asarray(query_ns, np.int64)
  if len(t_ns) == 1:
    return np.broadcast_to(T[0], query_ns.shape + (4, 4)).copy(), query_ns == t_ns[0]
  lo, hi, alpha = _bracket(t_ns, query_ns)
  q = rotations.mat_to_quat_xyzw(T[:, :3, :3])
  R = rotations.quat_xyzw_to_mat(rotations.slerp_xyzw(q[lo], q[hi], alpha))
  p = (1 - alpha)[:, None] * T[lo, :3, 3] + alpha[:, None] * T[hi, :3, 3]
  inside = (query_ns >= t_ns[0]) & (query_ns <= t_ns[-1])
  if max_gap_ns is not None:
    between = (query_ns > t_ns[lo]) & (query_ns < t_ns[hi])  # a query at a sample needs no gap check
    inside &= ~between | ((t_ns[hi] - t_ns[lo]) <= max_gap_ns)
  return rotations.make_T(R, p), inside


def interpolate_T_world_device(traj: Trajectory, query_ns: np.ndarray,
                               max_gap_us: int | None = 10_000) -> tuple[np.ndarray, np.ndarray]:
  """T_world_device (M, 4, 4) at (M,) device-clock ns, with inside (M,) bool.

  The ~1 kHz trajectory is dense; a gap over `max_gap_us` (10 ms by default) marks a tracking
  dropout, and frames inside it are not `inside`.
  """
  return interpolate_T(traj.tracking_timestamp_us * 1000, traj.T_world_device, query_ns,
                       None if max_gap_us is None else max_gap_us * 1000)


@dataclasses.dataclass(frozen=True)
class HandSamples:
  """Hand tracks at query times; hand axis order (left, right).

  Attributes:
    query_ns: (M,) int64.
    valid: (M, 2) bool.
    values: name -> (M, 2, ...) float64 (device frame, meters / unit normals), zeros where invalid.
    confidence: (M, 2), the lower confidence of the samples used; -1 where invalid.
  """
  query_ns: np.ndarray
  valid: np.ndarray
  values: dict[str, np.ndarray]
  confidence: np.ndarray


def sample_hand_track(t_us: np.ndarray, valid: np.ndarray, confidence: np.ndarray,
                      values: dict[str, np.ndarray], query_ns: np.ndarray,
                      max_gap_us: int = 150_000, tolerance_us: int = 17_000,
                      unit_vectors: tuple[str, ...] = ()) -> HandSamples:
  """Samples per-hand tracks (N, 2, ...) at (M,) query times.

  A hand is interpolated linearly between the two samples around the query when both are valid and
  at most `max_gap_us` apart; otherwise the nearest valid sample within `tolerance_us` is used;
  otherwise the hand is invalid at that time. Names in `unit_vectors` are renormalized.
  """
  t_ns = np.asarray(t_us, np.int64) * 1000
  query_ns = np.asarray(query_ns, np.int64)
  m = len(query_ns)
  if len(t_ns) == 1:
    lo = hi = np.zeros(m, np.int64)
    alpha = np.zeros(m)
  else:
    lo, hi, alpha = _bracket(t_ns, query_ns)
  both = (valid[lo] & valid[hi] & ((t_ns[hi] - t_ns[lo]) <= max_gap_us * 1000)[:, None]
          & ((query_ns >= t_ns[0]) & (query_ns <= t_ns[-1]))[:, None])
  d_lo = np.abs(query_ns - t_ns[lo])[:, None]
  d_hi = np.abs(query_ns - t_ns[hi])[:, None]
  near_lo = valid[lo] & (d_lo <= tolerance_us * 1000) & ((d_lo <= d_hi) | ~valid[hi])
  near_hi = valid[hi] & (d_hi <= tolerance_us * 1000) & ~near_lo
  ok = both | near_lo | near_hi
  a = np.where(both, alpha[:, None], np.where(near_hi, 1.0, 0.0))  # (M, 2) weight of the hi sample
  out = {}
  for name, arr in values.items():
    w = a.reshape(a.shape + (1,) * (arr.ndim - 2))
    v = (1 - w) * arr[lo] + w * arr[hi]
    if name in unit_vectors:
      v = v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)
    out[name] = np.where(ok.reshape(ok.shape + (1,) * (arr.ndim - 2)), v, 0.0)
  conf = np.where(both, np.minimum(confidence[lo], confidence[hi]),
                  np.where(near_hi, confidence[hi], confidence[lo]))
  return HandSamples(query_ns=query_ns, valid=ok, values=out, confidence=np.where(ok, conf, -1.0))


def sample_wrist_and_palm(poses: WristAndPalmPoses, query_ns: np.ndarray, **kw) -> HandSamples:
  """wrist_device, palm_device (M, 2, 3) and, for v2, the normals at frame times."""
  values = {"wrist_device": poses.wrist_device, "palm_device": poses.palm_device}
  if poses.version == 2:
    values.update(wrist_normal_device=poses.wrist_normal_device,
                  palm_normal_device=poses.palm_normal_device)
  return sample_hand_track(poses.tracking_timestamp_us, poses.valid, poses.confidence, values,
                           query_ns, unit_vectors=("wrist_normal_device", "palm_normal_device"), **kw)


def sample_hand_landmarks(results: HandTrackingResults, query_ns: np.ndarray, **kw) -> HandSamples:
  """landmarks_device (M, 2, 21, 3) and wrist_device (M, 2, 3) (origin of T_device_wrist)."""
  values = {"landmarks_device": results.landmarks_device,
            "wrist_device": results.T_device_wrist[..., :3, 3]}
  return sample_hand_track(results.tracking_timestamp_us, results.valid, results.confidence, values,
                           query_ns, **kw)


def camera_poses(traj: Trajectory, query_ns: np.ndarray, T_device_camera: np.ndarray,
                 max_gap_us: int | None = 10_000) -> tuple[np.ndarray, np.ndarray]:
  """T_camera_world (M, 4, 4) at (M,) device-clock ns, with inside (M,) bool.

  T_camera_world(t) = inverse(T_world_device(t) @ T_device_camera) for a camera rigidly on the
  device (T_device_camera (4, 4), e.g. undistort.T_device_pinhole); frames outside the trajectory or
  in a tracking dropout are not `inside` (see interpolate_T_world_device).
  """
  T_world_device, inside = interpolate_T_world_device(traj, query_ns, max_gap_us)
  return rotations.inv_T(T_world_device @ np.asarray(T_device_camera, np.float64)), inside


def hand_track_world(traj: Trajectory, t_us: np.ndarray, points_device: np.ndarray,
                     valid: np.ndarray, max_gap_us: int | None = 10_000
                     ) -> tuple[np.ndarray, np.ndarray]:
  """Hand points measured in the device frame, each taken to world through the SLAM pose at its
  own time.

  Args:
    t_us: (N,) tracking_timestamp_us of the hand samples.
    points_device: (N, 2, 3) per hand (left, right), device frame at t_us.
    valid: (N, 2) bool.
  Returns:
    points_world (N, 2, 3) float64 and valid (N, 2): also False where the trajectory has no pose.
  """
  T, inside = interpolate_T_world_device(traj, np.asarray(t_us, np.int64) * 1000, max_gap_us)
  p = np.asarray(points_device, np.float64)
  world = np.einsum("nij,nhj->nhi", T[:, :3, :3], p) + T[:, None, :3, 3]
  return world, np.asarray(valid, bool) & inside[:, None]
