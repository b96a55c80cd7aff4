"""Runs trained in child processes train what the same runs train in this process, and a failing
child is reported by name without stopping the others."""

import json
import os
import re

import pytest

from egomimic_jax.data import loader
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


def test_children_allocate_gpu_memory_on_demand_and_share_the_cores_unless_told_otherwise():
  runs = loader.RUNS_ON_HOST_ENV
  assert train_processes.child_environment(2, {}) == {"XLA_PYTHON_CLIENT_PREALLOCATE": "false",
                                                      runs: "2"}
  assert train_processes.child_environment(1, {}) == {}
  assert train_processes.child_environment(3, {"XLA_PYTHON_CLIENT_MEM_FRACTION": ".2"}) == {
      runs: "3"}
  assert train_processes.child_environment(3, {runs: "1"}) == {
      "XLA_PYTHON_CLIENT_PREALLOCATE": "false"}
  with pytest.raises(ValueError, match="at least 1"):
    train_processes.train_in_processes({}, processes=0)


def test_compiling_ahead_is_planned_only_where_data_are_to_be_collected(tmp_path, monkeypatch):
  """sweep.compile_ahead: runs of simulated data still to collect, the persistent cache on; a run
  with given datasets, or no cache, plans nothing."""
  planned = []
  monkeypatch.setattr(train_processes, "precompiling",
                      lambda todo, processes: planned.append((sorted(todo), processes)) or "ok")
  base = config("act")
  base.data.source = "sim"
  base.data.sim.root = str(tmp_path / "sim")
  plan = {tmp_path / "act_config_s0": ("act", 0, None),
          tmp_path / "act_config_s1": ("act", 1, None),  # the same program: compiled once
          tmp_path / "act_given_s0": ("act", 0, ("robot_ds", ""))}
  monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
  assert sweep.compile_ahead(base, plan, 4) is None and planned == []
  monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "cache"))
  assert sweep.compile_ahead(base, plan, 4) == "ok"
  assert planned == [([tmp_path / "act_config_s0"], 4)]


def test_runs_on_human_data_resolve_their_simulated_data_first(tmp_path, monkeypatch):
  """sweep.run_configs: the first resolve is of a run on human data, so that one resolve collects
  both datasets (and builds the robot one beside the human collection); the runs keep plan's
  order."""
  from experiments import sim_data  # noqa: PLC0415

  resolved = []
  monkeypatch.setattr(sim_data, "resolve", lambda c: resolved.append(c.method) or c)
  base = config("act")
  base.data.source = "sim"
  plan = {tmp_path / m: (m, 0, None) for m in ("act", "egomimic_no_human", "egomimic", "mimicplay")}
  plan[tmp_path / "given"] = ("act", 0, ("robot_ds", ""))
  runs = sweep.run_configs(base, plan)
  assert list(runs) == list(plan)
  assert [c.method for c in runs.values()] == ["act", "egomimic_no_human", "egomimic",
                                               "mimicplay", "act"]
  assert resolved == ["egomimic", "mimicplay", "act", "egomimic_no_human"]
  assert runs[tmp_path / "given"].data.robot_dataset == "robot_ds"


def test_a_failed_compile_ahead_is_reported_and_not_raised(tmp_path, capsys):
  c = config("act")
  c.method = "no_such_method"  # precompile.train_steps raises in the child
  ahead = train_processes.precompiling({tmp_path / "bad": c}, processes=1)
  ahead.wait()
  printed = capsys.readouterr().out
  assert re.search(r"compiling ahead in process \d+ failed \(exit code 1\); it is done where",
                   printed) and "no_such_method" in printed
  assert (tmp_path / "bad" / train_processes.PRECOMPILE_LOG).is_file()
  ahead.stop()


def test_the_evaluation_is_compiled_ahead_only_while_runs_are_left_to_train(runs, tmp_path,
                                                                            monkeypatch):
  jobs = []
  monkeypatch.setattr(train_processes, "Background",
                      lambda js, processes, verb, niceness: jobs.extend(js) or "ok")
  kwargs = dict(task="bowl", scene="default", episodes=3)
  monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
  assert sweep.compile_eval_ahead(runs, tmp_path / "eval_default", kwargs) is None
  monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "cache"))
  unfinished = {tmp_path / "new_run": config("act", steps=2)}
  assert sweep.compile_eval_ahead(unfinished, tmp_path / "eval_default", kwargs) == "ok"
  label, log, target, (dicts, kw) = jobs[0]
  assert target is sweep.compile_eval_job and kw == kwargs and len(dicts) == 1
  assert log == tmp_path / "compile_eval.log"
  jobs.clear()
  (tmp_path / "done").mkdir()  # an earlier evaluation of the run: it is evaluated again once
  (tmp_path / "done" / "summary.json").write_text(json.dumps(  # trained, so compiled ahead too
      {"task": "bowl", "policies": [{"name": "new_run"}]}))
  assert sweep.compile_eval_ahead(unfinished, tmp_path / "done", kwargs) == "ok" and jobs


def test_an_evaluation_is_skipped_only_at_every_runs_newest_checkpoint(tmp_path):
  """sweep.evaluated: a run trained on since its evaluation (a newer numbered checkpoint) makes
  the evaluation stale; a summary written before checkpoints were recorded is stale too."""
  runs = [tmp_path / "act_s0", tmp_path / "act_s1"]
  for w in runs:
    (w / "checkpoints" / "policy" / "2").mkdir(parents=True)
  out = tmp_path / "eval_default"
  out.mkdir()
  summary = {"task": "bowl", "policies": [{"name": "act_s0"}, {"name": "act_s1"}],
             "info": {"checkpoints": {w.name: {"checkpoint": str(w), "step": 2} for w in runs}}}
  (out / "summary.json").write_text(json.dumps(summary))
  names = [w.name for w in runs]
  assert sweep.evaluated(out, names, "bowl", runs)
  assert not sweep.evaluated(out, names, "laundry", runs)
  assert not sweep.evaluated(out, names[:1], "bowl", runs[:1])
  (runs[1] / "checkpoints" / "policy" / "4").mkdir()  # act_s1 trained to 4 steps since
  assert not sweep.evaluated(out, names, "bowl", runs)
  assert sweep.evaluated(out, names, "bowl")  # by names alone
  # other episodes than asked for: stale (a None setting is not checked)
  summary["info"].update(layout="grid", seed=0, episodes=45)
  (out / "summary.json").write_text(json.dumps(summary))
  assert sweep.evaluated(out, names, "bowl", settings=dict(layout="grid", seed=0, episode_s=None))
  assert not sweep.evaluated(out, names, "bowl", settings=dict(layout="random", seed=0))
  assert not sweep.evaluated(out, names, "bowl", settings=dict(episodes=90))
  del summary["info"]
  (out / "summary.json").write_text(json.dumps(summary))
  assert not sweep.evaluated(out, names[:1], "bowl", runs[:1])


def test_background_jobs_run_at_the_niceness_they_are_given(tmp_path):
  """A compile ahead of its use runs below the priority of the work it overlaps: `nice` in a shell
  the job starts reports the job's niceness."""
  base = os.nice(0)
  jobs = [(name, tmp_path / f"{name}.log", os.system, (f"nice > {tmp_path / name}.txt",))
          for name in ("lowered", "kept")]
  lowered = train_processes.Background(jobs[:1], niceness=train_processes.AHEAD_NICENESS)
  kept = train_processes.Background(jobs[1:])
  lowered.wait()
  kept.wait()
  assert int((tmp_path / "lowered.txt").read_text()) == min(19, base + 10)
  assert int((tmp_path / "kept.txt").read_text()) == base


def test_a_stopped_sweep_leaves_each_child_saved_at_its_last_step(tmp_path):
  """SIGTERM to the parent (a sweep at its time limit): its children are stopped and each saves
  the step it had reached (train/stop_signal.py), not only its last periodic checkpoint."""
  import signal
  import threading
  import time

  from egomimic_jax.train import checkpoint

  workdir = tmp_path / "long"
  c = config("act", steps=100_000, checkpoint_every=100_000, log_every=1)

  def stop_once_training():  # once its first step is logged
    metrics = workdir / "metrics.jsonl"
    while not (metrics.is_file() and metrics.read_text().strip()):
      time.sleep(0.2)
    os.kill(os.getpid(), signal.SIGTERM)

  threading.Thread(target=stop_once_training, daemon=True).start()
  with pytest.raises(SystemExit) as stopped:
    train_processes.train_in_processes({workdir: c}, processes=2)
  assert stopped.value.code == 128 + signal.SIGTERM
  steps = checkpoint.Checkpointer(workdir / "checkpoints" / "policy").all_steps()
  assert len(steps) == 1 and 0 < steps[0] < 100_000, steps
  assert "stopped by SIGTERM" in (workdir / train_processes.LOG_NAME).read_text()


def _deaf_to_sigterm(ready):
  """A child whose SIGTERM waits, as a training's does during a compile (its handler cannot run
  until the compile returns)."""
  import signal
  import time

  signal.signal(signal.SIGTERM, signal.SIG_IGN)
  ready.set()
  time.sleep(600)


def test_children_that_do_not_stop_share_one_grace_before_they_are_killed():
  """stop_children: three children deaf to SIGTERM are killed one grace after the request, not
  one grace each (three runs compiling at once took 75 s to stop)."""
  import multiprocessing
  import time

  ctx = multiprocessing.get_context("spawn")
  ready = [ctx.Event() for _ in range(3)]
  children = [ctx.Process(target=_deaf_to_sigterm, args=(r,)) for r in ready]
  for p in children:
    p.start()
  assert all(r.wait(60) for r in ready)
  t = time.monotonic()
  train_processes.stop_children(children, grace_s=2.0)
  waited = time.monotonic() - t
  assert all(not p.is_alive() for p in children)
  assert all(p.exitcode == -9 for p in children), [p.exitcode for p in children]
  assert 2.0 <= waited < 4.0, waited


_GROUP_SCRIPT = """
import sys
sys.path.insert(0, {tests!r})
from experiments import train_processes
from train_setup import config
c = config("act", steps=100_000, checkpoint_every=100_000, log_every=1)
train_processes.train_in_processes({{sys.argv[1]: c}}, processes=2)
"""


def test_a_signal_to_the_whole_group_still_leaves_each_child_saved(tmp_path):
  """SIGTERM to a sweep's whole process group (a time box's `timeout`, Ctrl-C in a terminal)
  reaches each child twice: directly, and as its parent's forward of it a moment later. The
  child still saves its step: here the direct one first, the parent's 0.2 s later (on a GPU the
  child's handler ran in between and the forward ended it unsaved, one H200, 2026-12-25)."""
  import pathlib
  import re
  import signal
  import subprocess
  import sys
  import time

  from egomimic_jax.train import checkpoint

  root = pathlib.Path(__file__).resolve().parents[1]
  workdir = tmp_path / "long"
  env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONUNBUFFERED="1",
             PYTHONPATH=os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]))
  p = subprocess.Popen([sys.executable, "-c", _GROUP_SCRIPT.format(tests=str(root / "tests")),
                        str(workdir)], cwd=root, env=env, start_new_session=True,
                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
  child, seen = None, []
  for line in p.stdout:
    seen.append(line)
    m = re.search(r"in process (\d+)", line)
    if m:
      child = int(m.group(1))
      break
  assert child, "".join(seen)[-3000:]
  metrics = workdir / "metrics.jsonl"
  deadline = time.monotonic() + 300
  while not (metrics.is_file() and metrics.read_text().strip()) and time.monotonic() < deadline:
    assert p.poll() is None, "".join(seen)[-3000:]
    time.sleep(0.2)
  os.kill(child, signal.SIGTERM)
  time.sleep(0.2)
  os.kill(p.pid, signal.SIGTERM)  # the parent forwards it
  out, _ = p.communicate(timeout=120)
  assert p.returncode == 128 + signal.SIGTERM, out[-3000:]
  log = (workdir / train_processes.LOG_NAME).read_text()
  assert "stopped by SIGTERM" in log, log[-2000:]
  steps = checkpoint.Checkpointer(workdir / "checkpoints" / "policy").all_steps()
  assert len(steps) == 1 and 0 < steps[0] < 100_000, steps


def test_a_run_starts_only_once_it_is_ready_and_a_raising_ready_ends_the_trainings(tmp_path):
  """ready(workdir) gates each pending run (experiments.scaling: its datasets built): the second
  run, ready only once the first has ended, starts after it although two could run at once; what
  ready raises (a failed build) is raised before anything else starts."""
  bad = config("act", steps=2)
  bad.method = "no_such_method"  # a child that ends within seconds (exit code 1)
  first, second = tmp_path / "first", tmp_path / "second"
  asked = []

  def ready(workdir):
    asked.append(workdir.name)
    log = first / train_processes.LOG_NAME
    return workdir == first or (log.is_file() and "no_such_method" in log.read_text())

  with pytest.raises(RuntimeError, match=r"(?s)first \(exit code 1\).*second \(exit code 1\)"):
    train_processes.train_in_processes({second: bad, first: bad}, processes=2, poll_s=0.2,
                                       ready=ready)
  assert (second / train_processes.LOG_NAME).stat().st_mtime >= (
      first / train_processes.LOG_NAME).stat().st_mtime
  assert asked.count("second") > 1  # asked again while the first one ran

  def broken(workdir):
    raise RuntimeError("robot_2h: building failed")

  with pytest.raises(RuntimeError, match="building failed"):
    train_processes.train_in_processes({tmp_path / "third": bad}, processes=2, ready=broken)
  assert not (tmp_path / "third").exists()
