"""The warning before a CPU batch large enough for XLA's CPU runtime stop."""

import io

from egomimic_jax import cpu_runtime


def test_warns_only_for_large_cpu_batches_on_several_cores():
  big = cpu_runtime.LARGE_BATCH
  for platform, envs, cores in (("gpu", 4096, 16), ("cpu", big - 1, 2), ("cpu", 4096, 1)):
    out = io.StringIO()
    assert cpu_runtime.warn_large_batch(envs, "x", platform, cores, out) is None
    assert out.getvalue() == ""
  out = io.StringIO()
  msg = cpu_runtime.warn_large_batch(big, "collect (episodes)", "cpu", 2, out)
  assert msg.startswith(f"collect (episodes): {big} environments in one CPU program on 2 cores")
  assert "taskset -c 0" in msg and "Known problems" in msg
  assert out.getvalue() == "warning: " + msg + "\n"


def test_usable_cores_is_the_affinity_mask():
  assert 1 <= cpu_runtime.usable_cores()
