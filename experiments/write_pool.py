"""The threads a collection writes its frames with (robot: zlib deflate of HDF5 chunks; human:
the RGB video's encoder). zlib and OpenCV let go of Python's lock while they work, so frames of
different episodes are written at once while the device simulates the next chunk."""

from __future__ import annotations

import os
from concurrent import futures


def from_config(cfg) -> futures.ThreadPoolExecutor | None:
  """A pool of `cfg.collect.write_threads` threads (0: one per core); None for 1 (inline)."""
  threads = int(cfg.collect.write_threads) or os.cpu_count() or 1
  return futures.ThreadPoolExecutor(threads) if threads > 1 else None


def for_each(pool: futures.Executor | None, fn, items) -> None:
  """fn(item) for every item, in the pool when there is one; the first error is raised."""
  for _ in (map if pool is None else pool.map)(fn, items):
    pass
