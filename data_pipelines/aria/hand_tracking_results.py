"""MPS hand tracking: hand_tracking/hand_tracking_results.csv, v1 and v2 (+ wrist/palm normals).

Official columns (Project Aria MPS docs, "MPS Output - Hand Tracking"), in file order:
  tracking_timestamp_us
  left_tracking_confidence, t{x,y,z}_left_landmark_{0..20}_device     meters, device frame
  right_tracking_confidence, t{x,y,z}_right_landmark_{0..20}_device
  t{x,y,z}_left_device_wrist, q{x,y,z,w}_left_device_wrist           T_device_wrist (hand frame,
  t{x,y,z}_right_device_wrist, q{x,y,z,w}_right_device_wrist          origin at the wrist)
  v2: n{x,y,z}_left_palm_device, n{x,y,z}_left_wrist_device, n{x,y,z}_right_palm_device,
      n{x,y,z}_right_wrist_device                                     unit normals, device frame
Confidence -1 marks a missing hand (its values are zeros, its quaternion (0, 0, 0, 1)).
"""

from __future__ import annotations

import dataclasses
import os
import pathlib

import numpy as np

from data_pipelines.aria import csv_table
from data_pipelines.aria import rotations
from data_pipelines.aria.errors import RecordingError
from data_pipelines.aria.hand_table import HANDS, HandRows, read_hand_table, zero_invalid

NUM_LANDMARKS = 21
# Landmark index -> name, as documented by MPS (5 is the wrist joint, 20 the palm center).
LANDMARK_NAMES = (
    "thumb_fingertip", "index_fingertip", "middle_fingertip", "ring_fingertip", "pinky_fingertip",
    "wrist", "thumb_intermediate", "thumb_distal", "index_proximal", "index_intermediate",
    "index_distal", "middle_proximal", "middle_intermediate", "middle_distal", "ring_proximal",
    "ring_intermediate", "ring_distal", "pinky_proximal", "pinky_intermediate", "pinky_distal",
    "palm_center")
WRIST_LANDMARK, PALM_LANDMARK = 5, 20


def _landmarks(hand: str) -> list[str]:
  return [f"t{a}_{hand}_landmark_{i}_device" for i in range(NUM_LANDMARKS) for a in "xyz"]


def _wrist_pose(hand: str) -> list[str]:
  return [f"{c}_{hand}_device_wrist" for c in ("tx", "ty", "tz", "qx", "qy", "qz", "qw")]


def _normal(hand: str, point: str) -> list[str]:
  return [f"n{a}_{hand}_{point}_device" for a in "xyz"]


V1_COLUMNS = (["tracking_timestamp_us"]
              + [c for h in HANDS for c in [f"{h}_tracking_confidence"] + _landmarks(h)]
              + [c for h in HANDS for c in _wrist_pose(h)])
NORMAL_COLUMNS = [c for h in HANDS for p in ("palm", "wrist") for c in _normal(h, p)]
V2_COLUMNS = V1_COLUMNS + NORMAL_COLUMNS


@dataclasses.dataclass(frozen=True)
class HandTrackingResults(HandRows):
  """21 landmarks and the wrist pose of both hands per frame; hand axis order HANDS = (left, right).

  Attributes:
    tracking_timestamp_us: (N,) int64, device clock, strictly increasing.
    confidence: (N, 2) float64; -1 (any value <= 0) where the hand is missing.
    landmarks_device: (N, 2, 21, 3) meters, device frame; zeros where invalid.
    T_device_wrist: (N, 2, 4, 4) hand (wrist) frame -> device frame; identity where invalid.
    wrist_normal_device, palm_normal_device: (N, 2, 3) (v2), zeros where invalid; None for v1.
  """
  tracking_timestamp_us: np.ndarray
  confidence: np.ndarray
  landmarks_device: np.ndarray
  T_device_wrist: np.ndarray
  wrist_normal_device: np.ndarray | None = None
  palm_normal_device: np.ndarray | None = None


def read_hand_tracking_results(path: str | os.PathLike,
                               require_tracked: bool = True) -> HandTrackingResults:
  """Reads a v1 or v2 hand_tracking_results.csv (v2 when all 12 normal columns are present)."""
  cols, conf, valid, present = read_hand_table(path, V1_COLUMNS, NORMAL_COLUMNS, require_tracked)
  t = cols["tracking_timestamp_us"]
  n = len(t)

  def stack(names_per_hand, shape):  # (N, 2, *shape)
    return np.stack([np.stack([cols[c] for c in names], -1).reshape((n,) + shape)
                     for names in names_per_hand], 1)

  landmarks = stack([_landmarks(h) for h in HANDS], (NUM_LANDMARKS, 3))
  pose = stack([_wrist_pose(h) for h in HANDS], (7,))
  quat = np.where(valid[..., None], pose[..., 3:], [0.0, 0.0, 0.0, 1.0])
  bad = np.argwhere(np.abs(np.linalg.norm(quat, axis=-1) - 1) > 1e-3)
  if bad.size:
    k, h = bad[0]
    raise RecordingError(path, f"columns qx..qw_{HANDS[h]}_device_wrist line {k + 2}",
                         "a unit quaternion for a tracked hand", f"{quat[k, h].tolist()}")
  T = rotations.make_T(rotations.quat_xyzw_to_mat(quat), np.where(valid[..., None], pose[..., :3], 0))
  normals = {p: zero_invalid(stack([_normal(h, p) for h in HANDS], (3,)), valid) if present else None
             for p in ("wrist", "palm")}
  return HandTrackingResults(
      tracking_timestamp_us=t, confidence=conf, landmarks_device=zero_invalid(landmarks, valid),
      T_device_wrist=T, wrist_normal_device=normals["wrist"], palm_normal_device=normals["palm"])


def write_hand_tracking_results(path: str | os.PathLike, results: HandTrackingResults) -> pathlib.Path:
  """Writes the official v2 columns (v1 without normals), atomically; missing hands as MPS does."""
  valid = results.valid
  by_name = {}
  landmarks = zero_invalid(np.asarray(results.landmarks_device, np.float64), valid)
  T = np.asarray(results.T_device_wrist, np.float64)
  quat = np.where(valid[..., None], rotations.mat_to_quat_xyzw(T[..., :3, :3]), [0.0, 0.0, 0.0, 1.0])
  trans = np.where(valid[..., None], T[..., :3, 3], 0.0)
  for i, h in enumerate(HANDS):
    by_name[f"{h}_tracking_confidence"] = np.where(valid[:, i], results.confidence[:, i], -1.0)
    by_name.update(zip(_landmarks(h), landmarks[:, i].reshape(len(results), -1).T))
    by_name.update(zip(_wrist_pose(h), np.concatenate([trans[:, i], quat[:, i]], -1).T))
    if results.version == 2:
      for p, arr in (("palm", results.palm_normal_device), ("wrist", results.wrist_normal_device)):
        by_name.update(zip(_normal(h, p), zero_invalid(np.asarray(arr, np.float64), valid)[:, i].T))
  names = V2_COLUMNS if results.version == 2 else V1_COLUMNS
  columns = [("tracking_timestamp_us", results.tracking_timestamp_us, "%d")]
  columns += [(c, by_name[c], "%.6g") for c in names[1:]]
  return csv_table.write_columns(path, columns)

