"""Training over two processes (jax.distributed, 2 fake CPU devices each) equals one process with
4 devices, through the real loop: the coordinator from JAX_COORDINATOR_ADDRESS / JAX_NUM_PROCESSES
/ JAX_PROCESS_ID, each process feeding its own rows of the global batch, orbax saving from both,
the run killed at step 2 and resumed to 4, metrics and summary written by process 0 alone.

Each run is a fresh interpreter (XLA_FLAGS and the distributed client must come before JAX
starts); tests/multiprocess_train.py is the process.
"""

import json
import pathlib
import socket
import subprocess
import sys

import fake_devices
import numpy as np
import pytest

pytestmark = pytest.mark.slow

HERE = pathlib.Path(__file__).parent
SCRIPT = HERE / "multiprocess_train.py"


def _free_port() -> int:
  with socket.socket() as s:
    s.bind(("localhost", 0))
    return s.getsockname()[1]


def _launch(workdir, steps: int, out, processes: int, devices: int):
  """Runs the training script in `processes` processes; returns their stdout texts."""
  port = _free_port()
  procs = []
  for i in range(processes):
    extra = {}
    if processes > 1:
      extra = dict(JAX_COORDINATOR_ADDRESS=f"localhost:{port}", JAX_NUM_PROCESSES=str(processes),
                   JAX_PROCESS_ID=str(i))
    procs.append(subprocess.Popen(
        [sys.executable, str(SCRIPT), str(workdir), str(steps), str(out)],
        env=fake_devices.env(devices, **extra), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
  outs = []
  try:
    for p in procs:
      so, se = p.communicate(timeout=900)
      assert p.returncode == 0, se[-4000:]
      outs.append(so)
  finally:
    for p in procs:
      if p.poll() is None:
        p.kill()
  return outs


def _lines(workdir):
  return [json.loads(l) for l in (pathlib.Path(workdir) / "metrics.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
  root = tmp_path_factory.mktemp("multiprocess")
  one = root / "one"
  _launch(one, 4, root / "one.npz", processes=1, devices=4)
  two = root / "two"
  first = _launch(two, 2, root / "two_first.npz", processes=2, devices=2)
  again = _launch(two, 4, root / "two.npz", processes=2, devices=2)
  return root, one, two, first + again


def test_each_process_joined_the_run(runs):
  _, _, _, outs = runs
  for i, out in enumerate(outs):
    assert f"OK process {i % 2} of 2, 4 devices" in out, out


def test_two_processes_train_what_one_process_trains(runs):
  root, _, _, _ = runs
  one, two = np.load(root / "one.npz"), np.load(root / "two.npz")
  assert sorted(one.files) == sorted(two.files)
  diff = np.concatenate([np.abs(one[k] - two[k]).ravel() for k in one.files])
  # As in test_sharding: the gradient all-reduce sums in another order; Adam can turn a ~0
  # gradient's noise into a full-size update, bounded by the steps' learning rates.
  import train_setup
  lr = train_setup.config("egomimic").train.optimizer.lr
  assert diff.max() <= 4 * lr * 1.01, diff.max()
  assert (diff <= 1e-5).mean() > 0.99, (diff <= 1e-5).mean()


def test_process_zero_alone_writes_the_run_files_and_the_resume_continues(runs):
  _, one, two, _ = runs
  a, b = _lines(one), _lines(two)
  assert [l["step"] for l in a] == [1, 2, 3, 4]
  assert [l["step"] for l in b] == [1, 2, 3, 4]  # once each: not one line per process
  np.testing.assert_allclose([l["loss"] for l in b], [l["loss"] for l in a], rtol=1e-4)
  steps = sorted(int(p.name) for p in (two / "checkpoints").glob("*/*") if p.name.isdigit())
  assert steps == [2, 4], steps
  summary = (two / "summary.md").read_text()
  assert "| 4 | 2 |" in summary, summary  # 4 steps, resumed from 2
  assert "devices: 4 x cpu" in summary


def test_the_checkpoint_of_four_devices_loads_for_evaluation_on_one(runs):
  """What the two processes saved together is one checkpoint: the evaluation's loader reads it on
  this single-device process, with the parameters process 0 held."""
  import jax
  from egomimic_jax.train import checkpoint
  root, _, two, _ = runs
  _, variables, meta = checkpoint.load_policy(two / "checkpoints" / "policy")
  assert meta["step"] == 4
  saved = np.load(root / "two.npz")
  loaded = {jax.tree_util.keystr(p): np.asarray(x)
            for p, x in jax.tree_util.tree_flatten_with_path(variables["params"])[0]}
  assert sorted(loaded) == sorted(saved.files)
  for k in saved.files:
    np.testing.assert_array_equal(loaded[k], saved[k], err_msg=k)
