"""Python in a fresh interpreter with N fake CPU devices, for the sharding and multi-process tests.

XLA fixes the device count when JAX starts, so code that needs other than this session's one
device runs in a child process; the repository root and tests/ are on its path, so it imports
the project and the tests' helpers (train_setup) alike.
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

TESTS = pathlib.Path(__file__).resolve().parent
ROOT = TESTS.parent


def env(devices: int, **extra: str) -> dict:
  """This process's environment for a child with `devices` CPU devices; JAX_* variables of this
  process (a coordinator, say) are dropped, `extra` added."""
  out = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
  flags = out.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={devices}"
  out.update(JAX_PLATFORMS="cpu", XLA_FLAGS=flags.strip(), **extra)
  out["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(TESTS), out.get("PYTHONPATH", "")])
  return out


def run(code: str, devices: int, timeout: float = 900) -> subprocess.CompletedProcess:
  """Runs `code` (python -c) with `devices` CPU devices from the repository root; the caller
  checks returncode and stdout."""
  return subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env(devices),
                        capture_output=True, text=True, timeout=timeout)
