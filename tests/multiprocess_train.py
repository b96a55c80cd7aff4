"""One process of a (possibly multi-process) training run, for tests/test_multiprocess.py.

  python tests/multiprocess_train.py WORKDIR STEPS OUT.npz

JAX_COORDINATOR_ADDRESS / JAX_NUM_PROCESSES / JAX_PROCESS_ID (set by the test) make it one of
several processes that `loop.train` joins through `jax.distributed`; XLA_FLAGS gives each its fake
CPU devices. Every process reads its own rows of one global batch per step, as the dataset loader
does (rows [i * B_local, (i + 1) * B_local) of process i), so a run over 2 processes x 2 devices
sees the same global batches as one process with 4 devices. Process 0 writes the final parameters
(its local copy of the replicated state) to OUT.npz.
"""

from __future__ import annotations

import dataclasses
import sys

import jax
import numpy as np

import train_setup
from egomimic_jax.data import batch_source
from egomimic_jax.data.schema import HAND, ROBOT
from egomimic_jax.train import loop


@dataclasses.dataclass(frozen=True)
class ProcessSlice:
  """This process's rows of a global synthetic batch (what DatasetSource does with records)."""
  whole: batch_source.SyntheticSource
  process_index: int
  process_count: int

  def get(self, step: int) -> dict:
    b = self.whole.global_batch // self.process_count
    lo = self.process_index * b
    return jax.tree.map(lambda x: x[lo:lo + b], self.whole.get(step))

  def spec(self) -> dict:
    return self.whole.spec()

  def norm_stats(self) -> dict:
    return self.whole.norm_stats()

  def fingerprint(self) -> str:
    return self.whole.fingerprint()


def config(steps: int):
  c = train_setup.config("egomimic", steps=steps, checkpoint_every=2, log_every=1,
                         async_checkpoints=True)
  c.data.update(robot_batch=8, hand_batch=8)
  return c


def main(workdir: str, steps: int, out: str) -> None:
  c = config(steps)
  d = c.data
  # Joined here, before train() (which finds it joined), because the sources need the index.
  from egomimic_jax.train import sharding
  sharding.maybe_initialize_distributed(c.train.distributed)
  sources = {}
  for emb, b in ((ROBOT, d.robot_batch), (HAND, d.hand_batch)):
    whole = batch_source.SyntheticSource(emb, b, tuple(d.head_hw), tuple(d.wrist_hw), d.chunk,
                                         c.seed)
    sources[emb] = ProcessSlice(whole, jax.process_index(), jax.process_count())
  summary = loop.train(c, workdir, sources=sources)
  state = summary["stages"][-1]["state"]
  params = jax.tree_util.tree_flatten_with_path(state.params)[0]
  if jax.process_index() == 0:
    np.savez(out, **{jax.tree_util.keystr(p): np.asarray(x.addressable_shards[0].data)
                     for p, x in params})
  print(f"OK process {jax.process_index()} of {jax.process_count()}, {jax.device_count()} devices")


if __name__ == "__main__":
  main(sys.argv[1], int(sys.argv[2]), sys.argv[3])
