"""Per-embodiment Gaussian (z-score) normalization of proprioception and actions.

Statistics are per dimension, pooled over steps and, for action chunks, over the chunk axis (one
mean per coordinate, not per chunk step), computed over the train split with masks honoured: padded
chunk steps and untracked hands do not count. They accumulate episode by episode (Chan et al.'s
parallel form of Welford's update, in float64), so a builder never holds the split in memory, and
partial accumulators from parallel workers merge exactly.

  acc = StatsAccumulator()
  for episode in train_split:
    acc.add_batch({"proprio": p, "pose_actions": a, "pose_mask": m, ...})
  stats = acc.finalize("robot")          # NormStats; stats.save(path) / NormStats.load(path)
  batch = normalize(batch, stats)        # numpy or jax arrays, inside jit too
  actions = unnormalize({"pose_actions": pred}, stats)["pose_actions"]

std has a floor (`epsilon`, in the field's units) so a dimension that never moves in the data (a
gripper left open) maps to finite values. Mode "no_action_norm" leaves the action fields as they are
(the ablation) and still normalizes proprioception.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib

import numpy as np

FORMAT = "egomimic_jax.normalization/1"
MODES = ("gaussian", "no_action_norm")
ACTION_KEYS = ("pose_actions", "joint_actions")
# The mask of each normalized field in a batch (schema.py); a mask absent from the batch: every row
# counts. proprio_mask (N, 2) is a builder's, not the schema's: a hand dataset's missing hands (0)
# are not samples of where hands are.
MASK_KEYS = {"proprio": "proprio_mask", "pose_actions": "pose_mask", "joint_actions": "joint_mask"}
DEFAULT_EPSILON = 1e-3  # m for positions, rad for joints: well under any real motion's spread


@dataclasses.dataclass(frozen=True)
class Gaussian:
  """mean, std: (D,) float32, std floored at epsilon; count: (D,) samples each was taken over."""
  mean: np.ndarray
  std: np.ndarray
  count: np.ndarray


@dataclasses.dataclass(frozen=True)
class NormStats:
  """Statistics of one embodiment's dataset: field name (MASK_KEYS) -> Gaussian."""
  embodiment: str
  fields: dict[str, Gaussian]
  mode: str = "gaussian"
  epsilon: float = DEFAULT_EPSILON

  def __post_init__(self):
    if self.mode not in MODES:
      raise ValueError(f"normalization mode {self.mode!r}: expected one of {MODES}")

  def applies_to(self, key: str) -> bool:
    """Whether `normalize` changes field `key` (False: absent, or an action in no_action_norm)."""
    return key in self.fields and not (self.mode == "no_action_norm" and key in ACTION_KEYS)

  def with_mode(self, mode: str) -> NormStats:
    return dataclasses.replace(self, mode=mode)

  def to_json(self) -> dict:
    return dict(format=FORMAT, embodiment=self.embodiment, mode=self.mode, epsilon=self.epsilon,
                fields={k: dict(mean=g.mean.astype(np.float64).tolist(),
                                std=g.std.astype(np.float64).tolist(), count=g.count.tolist())
                        for k, g in self.fields.items()})

  @classmethod
  def from_json(cls, obj: dict) -> NormStats:
    if obj.get("format") != FORMAT:
      raise ValueError(f"normalization statistics: expected format {FORMAT!r}, found "
                       f"{obj.get('format')!r}")
    fields = {}
    for k, g in obj["fields"].items():
      mean, std = np.asarray(g["mean"], np.float32), np.asarray(g["std"], np.float32)
      if mean.shape != std.shape or mean.ndim != 1 or not np.all(std > 0):
        raise ValueError(f"normalization statistics, field {k!r}: expected equal-length mean and "
                         f"positive std, found shapes {mean.shape}, {std.shape}")
      fields[k] = Gaussian(mean, std, np.asarray(g["count"], np.int64))
    return cls(obj["embodiment"], fields, obj["mode"], float(obj["epsilon"]))

  def save(self, path: str | os.PathLike):
    path = pathlib.Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(self.to_json(), indent=1))
    os.replace(tmp, path)

  @classmethod
  def load(cls, path: str | os.PathLike) -> NormStats:
    return cls.from_json(json.loads(pathlib.Path(path).read_text()))


def _apply(batch: dict, stats: NormStats, fn) -> dict:
  out = dict(batch)
  for k in batch:
    if stats.applies_to(k):
      g = stats.fields[k]
      x = batch[k]
      if x.shape[-1] != len(g.mean):
        raise ValueError(f"normalize {k!r}: statistics have {len(g.mean)} dims, array {x.shape}")
      out[k] = fn(x, g.mean.astype(x.dtype), g.std.astype(x.dtype))
  return out


def normalize(batch: dict, stats: NormStats) -> dict:
  """(x - mean) / std on each field of `batch` the stats apply to; other entries pass through.
  Arrays keep their type (numpy or jax) and dtype; pure, so it can run inside jit."""
  return _apply(batch, stats, lambda x, m, s: (x - m) / s)


def unnormalize(batch: dict, stats: NormStats) -> dict:
  """Inverse of `normalize`: x * std + mean."""
  return _apply(batch, stats, lambda x, m, s: x * s + m)


def _weights(values: np.ndarray, mask) -> np.ndarray:
  """Mask of shape values.shape[:-1] (per vector), values.shape[:-1] + (G,) (per group of D / G
  dims, e.g. (.., 100, 2) per arm of (..., 100, 6)) or values.shape -> (..., D) float64 weights."""
  if mask is None:
    return np.ones(values.shape, np.float64)
  m = np.asarray(mask, bool)
  d = values.shape[-1]
  if m.shape == values.shape[:-1]:
    m = m[..., None]
  elif m.shape[:-1] == values.shape[:-1] and m.shape[-1] and d % m.shape[-1] == 0:
    m = np.repeat(m, d // m.shape[-1], -1)
  else:
    raise ValueError(f"mask {m.shape} does not fit values {values.shape}: expected "
                     f"{values.shape[:-1]}, {values.shape[:-1]} + (groups,) or {values.shape}")
  return np.broadcast_to(m, values.shape).astype(np.float64)


class GaussianAccumulator:
  """Running per-dimension count, mean and sum of squared deviations (float64)."""

  def __init__(self, dim: int):
    self.count = np.zeros(dim)
    self.mean = np.zeros(dim)
    self.m2 = np.zeros(dim)

  def _merge(self, n_b, mean_b, m2_b):
    n = self.count + n_b
    safe = np.maximum(n, 1)
    delta = mean_b - self.mean
    self.mean = self.mean + delta * n_b / safe
    self.m2 = self.m2 + m2_b + delta ** 2 * self.count * n_b / safe
    self.count = n

  def add(self, values, mask=None):
    """values (..., D); mask as in `_weights` (True = counts)."""
    x = np.asarray(values, np.float64)
    w = _weights(x, mask).reshape(-1, x.shape[-1])
    x = x.reshape(-1, x.shape[-1])
    n_b = w.sum(0)
    mean_b = (w * x).sum(0) / np.maximum(n_b, 1)
    self._merge(n_b, mean_b, (w * (x - mean_b) ** 2).sum(0))

  def merge(self, other: GaussianAccumulator):
    self._merge(other.count, other.mean, other.m2)

  def gaussian(self, epsilon: float) -> Gaussian:
    std = np.sqrt(self.m2 / np.maximum(self.count, 1))  # population std: datasets are large
    return Gaussian(self.mean.astype(np.float32), np.maximum(std, epsilon).astype(np.float32),
                    self.count.astype(np.int64))


class StatsAccumulator:
  """Accumulates the statistics of every field it is given, episode by episode."""

  def __init__(self):
    self.fields: dict[str, GaussianAccumulator] = {}

  def add(self, key: str, values, mask=None):
    values = np.asarray(values)
    acc = self.fields.setdefault(key, GaussianAccumulator(values.shape[-1]))
    if len(acc.mean) != values.shape[-1]:
      raise ValueError(f"field {key!r}: {values.shape[-1]} dims after {len(acc.mean)}")
    acc.add(values, mask)

  def add_batch(self, batch: dict):
    """Adds each field of MASK_KEYS present in `batch` (schema layout) under its mask."""
    for key, mask_key in MASK_KEYS.items():
      if key in batch:
        self.add(key, batch[key], batch.get(mask_key))

  def merge(self, other: StatsAccumulator):
    for k, acc in other.fields.items():
      if k in self.fields:
        self.fields[k].merge(acc)
      else:
        self.fields[k] = acc

  def finalize(self, embodiment: str, mode: str = "gaussian",
               epsilon: float = DEFAULT_EPSILON) -> NormStats:
    for k, acc in self.fields.items():
      if np.any(acc.count == 0):
        raise ValueError(f"field {k!r}: dims {np.flatnonzero(acc.count == 0).tolist()} had no "
                         "unmasked sample")
    return NormStats(embodiment, {k: a.gaussian(epsilon) for k, a in self.fields.items()}, mode,
                     epsilon)
