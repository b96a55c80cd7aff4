"""Test session setup: CPU, and XLA's cheap compile mode.

Tests compile far more than they run, so LLVM's expensive passes are turned off before JAX starts
(about 25% less compile time for the MJX step on 2 cores, at twice its run time).
"""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MUJOCO_GL", "egl")
_FAST = "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
  os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _FAST).strip()
