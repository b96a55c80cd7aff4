"""Runs trained in child processes train what the same runs train in this process, and a failing
child is reported by name without stopping the others."""

import json

import pytest

from egomimic_jax.train import loop
from experiments import sweep, train_processes
from train_setup import config


def _losses(workdir):
  rows = [json.loads(line) for line in (workdir / "metrics.jsonl").read_text().splitlines()]
  return [(r["stage"], r["step"], r["loss"]) for r in rows]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
  root = tmp_path_factory.mktemp("processes")
  out = {}
  for seed in (0, 1):
    c = config("act", steps=2)
    c.seed = seed
    out[root / f"act_s{seed}"] = c
  return out


def test_two_runs_at_once_equal_the_same_runs_one_after_the_other(runs, tmp_path):
  walls = train_processes.train_in_processes(runs, processes=2)
  assert sorted(walls) == sorted(runs)
  for workdir, c in runs.items():
    assert sweep.is_finished(c, workdir)
    assert "policy: 100%" in (workdir / train_processes.LOG_NAME).read_text()  # its bar
    here = tmp_path / workdir.name
    loop.train(c, here)
    got, want = _losses(workdir), _losses(here)
    assert [g[:2] for g in got] == [w[:2] for w in want] and got
    assert [g[2] for g in got] == pytest.approx([w[2] for w in want], rel=1e-5)
  assert _losses(list(runs)[0]) != _losses(list(runs)[1])  # the seeds differ
  sweep.train_all(runs, parallel=2)  # both finished: nothing is started


def test_a_failing_run_is_named_with_its_log_and_the_others_finish(tmp_path):
  bad = config("act", steps=2)
  bad.method = "no_such_method"
  good = config("act", steps=2)
  runs = {tmp_path / "bad": bad, tmp_path / "good": good}
  with pytest.raises(RuntimeError, match=r"(?s)bad \(exit code 1\).*no_such_method"):
    train_processes.train_in_processes(runs, processes=2)
  assert sweep.is_finished(good, tmp_path / "good")


def test_children_allocate_gpu_memory_on_demand_unless_told_otherwise():
  assert train_processes.child_environment(2, {}) == {"XLA_PYTHON_CLIENT_PREALLOCATE": "false"}
  assert train_processes.child_environment(1, {}) == {}
  assert train_processes.child_environment(3, {"XLA_PYTHON_CLIENT_MEM_FRACTION": ".2"}) == {}
  with pytest.raises(ValueError, match="at least 1"):
    train_processes.train_in_processes({}, processes=0)
