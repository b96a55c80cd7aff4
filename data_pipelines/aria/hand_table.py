"""What the two MPS hand-tracking CSVs share: the hand order, the confidence rule, the v1/v2 split.

Both hand_tracking/wrist_and_palm_poses.csv and hand_tracking/hand_tracking_results.csv start with
tracking_timestamp_us (device clock, us, strictly increasing) and one `{hand}_tracking_confidence`
per hand; a hand is valid where its confidence is > 0 (projectaria_tools' rule; MPS writes -1 and
zeros for a missing hand). A v2 file adds 12 unit-normal columns n{x,y,z}_{hand}_{palm,wrist}_device;
a file with only some of them is refused.
"""

from __future__ import annotations

import os

import numpy as np

from data_pipelines.aria import csv_table
from data_pipelines.aria.errors import RecordingError

HANDS = ("left", "right")
CONFIDENCE_COLUMNS = [f"{h}_tracking_confidence" for h in HANDS]


class HandRows:
  """Per-frame hand data: a dataclass with tracking_timestamp_us (N,), confidence (N, 2) and
  wrist_normal_device (N, 2, 3) or None (a v1 file) gets its length, validity and version here."""

  def __len__(self) -> int:
    return len(self.tracking_timestamp_us)

  @property
  def valid(self) -> np.ndarray:
    """(N, 2) bool: hand tracked in the frame (confidence > 0)."""
    return self.confidence > 0

  @property
  def version(self) -> int:
    return 1 if self.wrist_normal_device is None else 2


def read_hand_table(path: str | os.PathLike, v1_columns: list[str], normal_columns: list[str],
                    require_tracked: bool) -> tuple[dict, np.ndarray, np.ndarray, bool]:
  """The columns of a v1 or v2 hand CSV (v2 when all normal columns are present).

  Returns (columns by name, confidence (N, 2), valid (N, 2) bool, has_normals).
  Raises RecordingError: bad file or columns, non-increasing timestamps, a partial set of normal
  columns, or (with require_tracked) no row with a tracked hand.
  """
  names = set(csv_table.read_header(path))
  present = [c for c in normal_columns if c in names]
  if present and len(present) != len(normal_columns):
    missing = [c for c in normal_columns if c not in names]
    raise RecordingError(path, f"column '{missing[0]}'",
                         f"all {len(normal_columns)} normal columns of a v2 file, or none (v1)",
                         f"{len(present)} of {len(normal_columns)}")
  cols = csv_table.read_columns(path, v1_columns + normal_columns if present else v1_columns,
                                ints=("tracking_timestamp_us",))
  t = cols["tracking_timestamp_us"]
  csv_table.check_strictly_increasing(path, "tracking_timestamp_us", t)
  conf = np.stack([cols[c] for c in CONFIDENCE_COLUMNS], -1)
  valid = conf > 0
  if require_tracked and not valid.any():
    raise RecordingError(path, "/".join(CONFIDENCE_COLUMNS),
                         "at least one row with a tracked hand (confidence > 0)",
                         f"no tracked hand in {len(t)} rows")
  _check_finite_where_tracked(path, cols, valid)
  return cols, conf, valid, bool(present)


def _check_finite_where_tracked(path, cols: dict, valid: np.ndarray) -> None:
  """A tracked hand's positions, rotations and normals must be numbers (NaN and inf refused);
  an untracked hand's values are ignored (zeroed by the readers), whatever they hold."""
  for h, hand in enumerate(HANDS):
    rows = valid[:, h]
    for name, x in cols.items():
      if f"_{hand}_" not in name or name in CONFIDENCE_COLUMNS:
        continue
      bad = np.flatnonzero(rows & ~np.isfinite(x))
      if bad.size:
        k = int(bad[0])
        raise RecordingError(path, f"column '{name}' line {k + 2}",
                             f"a finite number where the {hand} hand is tracked (confidence > 0)",
                             repr(str(x[k])))


def zero_invalid(x: np.ndarray, valid: np.ndarray) -> np.ndarray:
  """Zeros the (N, 2, ...) entries of hands that are not valid ((N, 2) bool)."""
  return np.where(valid.reshape(valid.shape + (1,) * (x.ndim - 2)), x, 0.0)
