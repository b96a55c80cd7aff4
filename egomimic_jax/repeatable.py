"""Programs whose results repeat from one run to the next on a GPU.

XLA:GPU computes some reductions and scatter-adds with atomic additions, summed in whatever order
the threads arrive, so two runs of one program can differ in the last bits of a float. A
collection's physics grows such a difference through its contacts into another trajectory: on one
NVIDIA H200 (2026-12-25, bench/collect_repeat.py, suite part 28) the same 8 `bowl.py:quick`
demonstrations collected twice, each in a fresh process with an empty compilation cache, differed
from control step 58 on (qpos up to 4.5 rad apart by the end, 4.62 against 5.00 teleoperator
points), while with XLA's deterministic ops (`xla_gpu_deterministic_ops`: those operations without
atomics, in a fixed order) both runs wrote the same files, at 4% more wall time (235 s against
226 s). On the CPU every program repeats with or without the option.

  f = repeatable.jit(fun, cfg.collect.deterministic, donate_argnums=0)   # jax.jit's arguments

The option is given to each program's compile (jax.jit's compiler_options), not to the process
(XLA_FLAGS), so the programs that ask for it (the collections', experiments/collect.py and
human_recorder.py; the evaluation's, eval/rollout.py) get it and a training in the same process
keeps XLA's default kernels. That this per-program form repeats as the process-wide flag did is
checked by suite part 28 (collections) and part 30 (evaluation), not yet run on a GPU.
"""

from __future__ import annotations

import jax

OPTIONS = {"xla_gpu_deterministic_ops": True}


def compiler_options(deterministic: bool) -> dict | None:
  """jax.jit's compiler_options for a program that must repeat; None: XLA's defaults."""
  return dict(OPTIONS) if deterministic else None


def jit(fun, deterministic: bool, **kwargs):
  """jax.jit(fun, **kwargs), compiled with OPTIONS when `deterministic`."""
  return jax.jit(fun, compiler_options=compiler_options(bool(deterministic)), **kwargs)
