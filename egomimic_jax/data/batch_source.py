"""Batch sources: batch i is a pure function of (seed, i), so a resumed run sees the same data.

The trainer asks a source for one embodiment's process-local batch of a given step:

  source.get(step) -> dict of numpy arrays, leading axis B_local (data/schema.py's contract)
  source.spec()    -> the global batch's ShapeDtypeStructs (B_global, ...)
  source.norm_stats() -> JSON-able per-embodiment normalization statistics (saved in checkpoints)
  source.fingerprint() -> str identifying the data (saved in checkpoints)

It never holds an iterator position: a killed run restarts at step k by calling get(k). The dataset
loader implements the same protocol (an index permutation from (seed, epoch) and a per-step slice of
it); `SyntheticSource` stands in until the datasets exist.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from typing import Protocol

import jax
import numpy as np

from egomimic_jax.data import schema


class BatchSource(Protocol):
  embodiment: int

  def get(self, step: int) -> dict: ...

  def spec(self) -> dict: ...

  def norm_stats(self) -> dict: ...

  def fingerprint(self) -> str: ...


@functools.partial(jax.jit, static_argnums=(1, 2, 3, 4, 5))
def _synthetic(key, embodiment, batch, head_hw, wrist_hw, chunk):
  return schema.synthetic_batch(key, embodiment, batch, head_hw, wrist_hw, chunk)


@dataclasses.dataclass(frozen=True)
class SyntheticSource:
  """Random batches of the schema's shapes: fold_in(fold_in(key(seed), embodiment), step), then
  the process index, so every process draws a different slice of one global batch."""
  embodiment: int
  global_batch: int
  head_hw: tuple = (48, 64)
  wrist_hw: tuple = (48, 64)
  chunk: int = schema.CHUNK
  seed: int = 0
  process_index: int = 0
  process_count: int = 1

  def __post_init__(self):
    for f in ("head_hw", "wrist_hw"):
      object.__setattr__(self, f, tuple(getattr(self, f)))
    if self.global_batch % self.process_count:
      raise ValueError(f"batch {self.global_batch} does not split over {self.process_count} "
                       "processes")

  def get(self, step: int) -> dict:
    key = jax.random.fold_in(jax.random.fold_in(jax.random.key(self.seed), self.embodiment), step)
    key = jax.random.fold_in(key, self.process_index)
    b = self.global_batch // self.process_count
    return schema.as_numpy(_synthetic(key, self.embodiment, b, self.head_hw, self.wrist_hw,
                                      self.chunk))

  def spec(self) -> dict:
    return schema.batch_spec(self.embodiment, self.global_batch, self.head_hw, self.wrist_hw,
                             self.chunk)

  def norm_stats(self) -> dict:
    # Synthetic arrays are drawn already standardized: the identity normalization.
    p = schema.ROBOT_PROPRIO if self.embodiment == schema.ROBOT else schema.HAND_PROPRIO
    stats = {"proprio": {"mean": [0.0] * p, "std": [1.0] * p},
             "pose_actions": {"mean": [0.0] * schema.POSE_DIM, "std": [1.0] * schema.POSE_DIM}}
    if self.embodiment == schema.ROBOT:
      stats["joint_actions"] = {"mean": [0.0] * schema.JOINT_DIM, "std": [1.0] * schema.JOINT_DIM}
    return stats

  def fingerprint(self) -> str:
    desc = dict(dataclasses.asdict(self), kind="synthetic")
    desc.pop("process_index")
    return "synthetic-" + hashlib.sha256(json.dumps(desc, sort_keys=True).encode()).hexdigest()[:16]
