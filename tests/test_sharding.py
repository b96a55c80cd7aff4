"""Data parallelism on 8 fake CPU devices gives the single-device step's result.

XLA_FLAGS must be set before JAX starts, so the comparison runs in a fresh interpreter. Dropout and
latent noise stay on: with jax_threefry_partitionable (the default) random bits depend on the key
and the global shape only, not on how the batch is split, so both runs draw the same masks.
"""

import textwrap

import fake_devices
import jax
import pytest

from egomimic_jax.train import sharding

_SCRIPT = textwrap.dedent("""
  import jax, numpy as np
  import train_setup
  from egomimic_jax.data import batch_source
  from egomimic_jax.data.schema import ROBOT
  from egomimic_jax.train import methods, sharding
  assert jax.device_count() == 8, jax.devices()
  assert jax.config.jax_threefry_partitionable
  mesh8 = sharding.make_mesh(jax.devices())
  assert sharding.local_batch_size(32, mesh8) == 32
  try:
    sharding.local_batch_size(9, mesh8)
    raise AssertionError("a batch of 9 over 8 devices was accepted")
  except ValueError as e:
    assert "does not split" in str(e), e
  c = methods.resolve(train_setup.config("act"))
  prog = methods.program(c, methods.stages(c)[0])
  d = c.data
  src = batch_source.SyntheticSource(ROBOT, 8, d.head_hw, d.wrist_hw, d.chunk, 0)
  init_fn = methods.make_init_fn(prog, {ROBOT: src.spec()})
  results = []
  for devices in (jax.devices()[:1], jax.devices()):
    mesh = sharding.make_mesh(devices)
    state, _ = sharding.init_replicated(init_fn, mesh, jax.random.key(0))
    step = methods.compiled_step(prog, sharding.replicated(mesh))
    rng = jax.device_put(jax.random.key(1), sharding.replicated(mesh))
    losses = []
    for s in range(2):
      batch = sharding.put_batch(src.get(s), mesh)
      assert len(batch["proprio"].sharding.device_set) == len(devices)
      state, m = step(state, batch, None, rng)
      losses.append(float(m["loss"]))
    assert len(state.params["query_embed"].sharding.device_set) == len(devices)  # replicated
    results.append((losses, jax.device_get(state.params)))
  (l1, p1), (l8, p8) = results
  np.testing.assert_allclose(l1, l8, rtol=1e-5)
  # Adam divides by sqrt(second moment): where a gradient entry is ~0, summation-order noise can
  # flip the sign of a full-size (lr) update. So: 99% of entries agree to 1e-5 (99.9% seen), none
  # differs by more than the two steps could move it (2 * lr).
  diff = np.concatenate([np.abs(a - b).ravel() for a, b in zip(jax.tree.leaves(p1),
                                                               jax.tree.leaves(p8))])
  lr = c.train.optimizer.lr
  assert diff.max() <= 2 * lr * 1.01, diff.max()
  assert (diff <= 1e-5).mean() > 0.99, (diff <= 1e-5).mean()
  print("OK", l1, l8)
""")


def test_eight_devices_equal_one():
  r = fake_devices.run(_SCRIPT, devices=8, timeout=600)
  assert r.returncode == 0, r.stderr[-4000:]
  assert "OK" in r.stdout


def test_batch_size_on_this_process():
  """The local batch on this process's devices (one CPU device here; a batch that does not split
  over 8 devices is refused in the 8-device script above)."""
  mesh = sharding.make_mesh()
  n = jax.device_count()
  assert sharding.local_batch_size(4 * n, mesh) == 4 * n // jax.process_count()


def test_distributed_initialization_reads_the_launch_environment(monkeypatch):
  """The coordinator and this process's rank come from the environment a hand launch sets; a
  half-set or malformed one is refused with the variable's name. (The launch itself:
  tests/test_multiprocess.py, slow.)"""
  calls = []
  monkeypatch.setattr(jax.distributed, "is_initialized", lambda: False)
  monkeypatch.setattr(jax.distributed, "initialize", lambda *a, **k: calls.append((a, k)))
  for k in ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID"):
    monkeypatch.delenv(k, raising=False)
  assert not sharding.maybe_initialize_distributed("auto") and not calls
  monkeypatch.setenv("JAX_COORDINATOR_ADDRESS", "host0:12355")
  assert not sharding.maybe_initialize_distributed(False) and not calls
  monkeypatch.setenv("JAX_NUM_PROCESSES", "4")
  with pytest.raises(ValueError, match="JAX_NUM_PROCESSES and JAX_PROCESS_ID"):
    sharding.maybe_initialize_distributed("auto")
  monkeypatch.setenv("JAX_PROCESS_ID", "two")
  with pytest.raises(ValueError, match="JAX_PROCESS_ID='two': expected an integer"):
    sharding.maybe_initialize_distributed("auto")
  monkeypatch.setenv("JAX_PROCESS_ID", "2")
  assert sharding.maybe_initialize_distributed("auto")
  assert calls == [(("host0:12355",), {"num_processes": 4, "process_id": 2})]
  monkeypatch.setattr(jax.distributed, "is_initialized", lambda: True)
  assert sharding.maybe_initialize_distributed(True) and len(calls) == 1  # once per process


def test_importing_the_training_code_starts_no_backend():
  """jax.distributed.initialize() must come before the XLA backend starts; a module-level jax
  array in anything the trainer imports would start it at import and break every multi-host run."""
  code = ("import jax._src.xla_bridge as xb\n"
          "import experiments.cotrain, egomimic_jax.train.loop, data_pipelines.build\n"
          "assert not xb.backends_are_initialized(), 'the XLA backend started at import'\n")
  r = fake_devices.run(code, devices=1, timeout=300)
  assert r.returncode == 0, r.stderr[-3000:]
