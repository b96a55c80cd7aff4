"""MPS hand tracking: hand_tracking/wrist_and_palm_poses.csv, v1 (positions) and v2 (+ normals).

Official columns (Project Aria MPS docs, "MPS Output - Hand Tracking"):
  tracking_timestamp_us                          device clock, us (the trajectory's clock)
  left_tracking_confidence                       0..1; -1 when the hand is missing in the frame
  t{x,y,z}_left_wrist_device, t{x,y,z}_left_palm_device     meters, device frame
  right_tracking_confidence, t{x,y,z}_right_wrist_device, t{x,y,z}_right_palm_device
  v2 adds n{x,y,z}_{left,right}_{palm,wrist}_device          unit normals, device frame

A hand is valid where its confidence is > 0 (the rule of projectaria_tools' reader); MPS writes
missing hands as confidence -1 with zeros. Some MPS v2 files misplace the -1 of a missing hand by a
few columns (the Project Aria sample has rows with right_tracking_confidence 0 and
nx_left_palm_device -1): the `> 0` rule reads those as missing too, and invalid entries are zeroed.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib

import numpy as np

from data_pipelines.aria import csv_table
from data_pipelines.aria.hand_table import HANDS, HandRows, read_hand_table, zero_invalid


def _vec(kind: str, hand: str, point: str) -> list[str]:
  return [f"{kind}{a}_{hand}_{point}_device" for a in "xyz"]


V1_COLUMNS = ["tracking_timestamp_us"] + [
    c for h in HANDS
    for c in [f"{h}_tracking_confidence"] + _vec("t", h, "wrist") + _vec("t", h, "palm")]
NORMAL_COLUMNS = [c for h in HANDS for c in _vec("n", h, "palm") + _vec("n", h, "wrist")]
V2_COLUMNS = V1_COLUMNS + NORMAL_COLUMNS


@dataclasses.dataclass(frozen=True)
class WristAndPalmPoses(HandRows):
  """Per-frame wrist and palm of both hands; hand axis order is HANDS = (left, right).

  Attributes:
    tracking_timestamp_us: (N,) int64, device clock, strictly increasing.
    confidence: (N, 2) float64; -1 (or any value <= 0) where the hand is missing.
    wrist_device, palm_device: (N, 2, 3) float64, meters in the device frame; zeros where invalid.
    wrist_normal_device, palm_normal_device: (N, 2, 3) unit vectors (v2), zeros where invalid; None
      for a v1 file.
  """
  tracking_timestamp_us: np.ndarray
  confidence: np.ndarray
  wrist_device: np.ndarray
  palm_device: np.ndarray
  wrist_normal_device: np.ndarray | None = None
  palm_normal_device: np.ndarray | None = None


def read_wrist_and_palm_poses(path: str | os.PathLike,
                              require_tracked: bool = True) -> WristAndPalmPoses:
  """Reads a v1 or v2 wrist_and_palm_poses.csv (v2 when all 12 normal columns are present).

  Raises:
    RecordingError: bad file or columns, non-increasing timestamps, a partial set of normal columns,
      or (with require_tracked) no row with a tracked hand.
  """
  cols, conf, valid, present = read_hand_table(path, V1_COLUMNS, NORMAL_COLUMNS, require_tracked)
  t = cols["tracking_timestamp_us"]

  def get(kind, point):  # (N, 2, 3)
    per_hand = [np.stack([cols[c] for c in _vec(kind, h, point)], -1) for h in HANDS]
    return zero_invalid(np.stack(per_hand, 1), valid)

  return WristAndPalmPoses(
      tracking_timestamp_us=t, confidence=conf,
      wrist_device=get("t", "wrist"), palm_device=get("t", "palm"),
      wrist_normal_device=get("n", "wrist") if present else None,
      palm_normal_device=get("n", "palm") if present else None)


def write_wrist_and_palm_poses(path: str | os.PathLike, poses: WristAndPalmPoses) -> pathlib.Path:
  """Writes the official v2 columns (v1 when `poses` has no normals), atomically.

  A hand that is not valid (confidence <= 0) is written as MPS writes a missing hand: confidence -1
  and zeros, whatever the arrays hold there. Values get 6 significant digits, as MPS writes them.
  """
  valid = poses.valid
  conf = np.where(valid, poses.confidence, -1.0)
  fields = {"t": {"wrist": poses.wrist_device, "palm": poses.palm_device}}
  if poses.version == 2:
    fields["n"] = {"wrist": poses.wrist_normal_device, "palm": poses.palm_normal_device}
  columns = [("tracking_timestamp_us", poses.tracking_timestamp_us, "%d")]
  names = V2_COLUMNS if poses.version == 2 else V1_COLUMNS
  by_name = {}
  for kind, points in fields.items():
    for point, arr in points.items():
      arr = zero_invalid(np.asarray(arr, np.float64), valid)
      for i, h in enumerate(HANDS):
        for j, c in enumerate(_vec(kind, h, point)):
          by_name[c] = arr[:, i, j]
  for i, h in enumerate(HANDS):
    by_name[f"{h}_tracking_confidence"] = conf[:, i]
  columns += [(c, by_name[c], "%.6g") for c in names[1:]]
  return csv_table.write_columns(path, columns)
