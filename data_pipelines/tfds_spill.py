"""TFDS's dataset writer without TensorFlow, for splits larger than its in-memory shuffle buffer.

TFDS shuffles a split's serialized records in memory up to `shuffle.MAX_MEM_BUFFER_SIZE` (1 GB in
tensorflow-datasets 4.9) and past that spills them into 1000 bucket files, which it opens, tests
and removes through `tf.io.gfile`. Without TensorFlow installed (this project reads and writes
ArrayRecord without it) a split of more than 1 GB of records fails there with "No module named
'tensorflow'": about 50 episodes of 40 s at the `cpu` sizes, far fewer at the sim-default ones.

`use_local_files()` gives the shuffler module a stand-in for exactly those calls, on local paths
(open, os.path.exists, os.remove). The buckets and the order of the records are TFDS's own, so a
spilled build writes the same dataset as one that stayed in memory. Nothing changes when
TensorFlow is importable.
"""

from __future__ import annotations

import importlib.util
import os
import types

from tensorflow_datasets.core import shuffle


class _NeverRaised(Exception):
  """Stands in for tf.errors.ResourceExhaustedError, which local file calls do not raise (they
  raise OSError, e.g. EMFILE for too many open files, which then propagates as it is)."""


def _local(path) -> str:
  path = os.fspath(path)
  if "://" in path:
    raise ValueError(f"{path}: TFDS spills this split's records to disk there, which needs "
                     "TensorFlow for a non-local path; build into a local folder or install "
                     "tensorflow")
  return path


def _gfile(path, mode: str = "r"):
  return open(_local(path), mode)


LOCAL_TF = types.SimpleNamespace(
    io=types.SimpleNamespace(gfile=types.SimpleNamespace(
        GFile=_gfile, exists=lambda p: os.path.exists(_local(p)),
        remove=lambda p: os.remove(_local(p)))),
    errors=types.SimpleNamespace(ResourceExhaustedError=_NeverRaised))


def tensorflow_available() -> bool:
  return importlib.util.find_spec("tensorflow") is not None


def use_local_files() -> bool:
  """Points TFDS's shuffler at local files when TensorFlow is absent; True when it did."""
  if tensorflow_available():
    return False
  shuffle.tf = LOCAL_TF
  return True
