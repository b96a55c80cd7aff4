"""A warning for XLA's CPU runtime stop on large batches.

On a CPU with two or more cores, jaxlib 0.10.2 can stop for good while it runs a compiled batch of
64 or more environments: no error, no progress, every XLA worker thread idle (docs/PERFORMANCE.md,
section "Physics"). Pinned to one core (`taskset -c 0 ...`), where XLA's CPU thread pools get one
thread each, the same programs finish. Smaller batches of the Groceries scene (16 and 20) have
stopped too, the bowl scene's quality runs of 48 never. Entry points that run such batches call `warn_large_batch`
before they compile, so a run that is about to stop says why and what avoids it.
"""

from __future__ import annotations

import os
import sys

import jax

LARGE_BATCH = 64  # environments in one CPU program from which the stop has been seen


def usable_cores() -> int:
  """Cores this process may run on (its affinity mask, where the OS has one)."""
  if hasattr(os, "sched_getaffinity"):
    return len(os.sched_getaffinity(0))
  return os.cpu_count() or 1


def warn_large_batch(envs: int, where: str, platform: str | None = None, cores: int | None = None,
                     stream=None) -> str | None:
  """Writes a warning to `stream` (stderr) and returns it when `envs` environments are about to
  run in one program on the CPU with more than one usable core; else None."""
  platform = jax.default_backend() if platform is None else platform
  cores = usable_cores() if cores is None else cores
  if platform != "cpu" or envs < LARGE_BATCH or cores <= 1:
    return None
  msg = (f"{where}: {envs} environments in one CPU program on {cores} cores; XLA's CPU runtime "
         f"can stop for good at this size (README, 'Known problems'). If the run makes no progress, "
         f"pin it to one core (taskset -c 0 python ...) or use batches under {LARGE_BATCH}.")
  print("warning: " + msg, file=stream or sys.stderr, flush=True)
  return msg
