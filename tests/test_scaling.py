"""experiments/scaling.py: its layouts, its table over several evaluations, its parallel builds."""

import json
import pathlib

import pytest

from bowl_results import bowl_results
from raw_folders import human_folder, robot_folder
from egomimic_jax.eval import report
from experiments import scaling


def test_layouts_parse_and_name_their_folders():
  assert scaling.parse_layouts(["grid", "random:1", "collected"]) == [
      ("grid", 0), ("random", 1), ("collected", 0)]
  assert scaling.eval_dir_name("default", {}, "grid", 0) == "eval_default"  # the paper's protocol
  assert scaling.eval_dir_name("new", {}, "random", 1) == "eval_new_random_s1"
  assert scaling.eval_dir_name("default", {}, "grid", 3) == "eval_default_grid_s3"
  for bad in (["spiral"], ["random:x"], ["grid", "grid:0"], []):
    with pytest.raises(ValueError, match="--layouts"):
      scaling.parse_layouts(bad)


RUNS = [dict(name="act_s0", method="act", robot_h=0.85, human_h=0.0),
        dict(name="nohuman_s0", method="egomimic_no_human", robot_h=0.57, human_h=0.0),
        dict(name="ego_s0", method="egomimic", robot_h=0.57, human_h=0.28)]


def test_a_row_per_configuration_and_layout(tmp_path):
  grid = [bowl_results("act_s0", "act", [0, 0, 0]),
          bowl_results("nohuman_s0", "egomimic_no_human", [0, 1, 0]),
          bowl_results("ego_s0", "egomimic", [0, 0, 0])]
  rand = [bowl_results("act_s0", "act", [2, 0, 0]),
          bowl_results("nohuman_s0", "egomimic_no_human", [2, 2, 0]),
          bowl_results("ego_s0", "egomimic", [4, 2, 6])]
  report.write(tmp_path / "eval_default", grid, {})
  report.write(tmp_path / "eval_default_random_s1", rand, {})
  paths = scaling.write_outputs(tmp_path, RUNS, {"grid": tmp_path / "eval_default",
                                                 "random_s1": tmp_path / "eval_default_random_s1"})
  rows = json.loads((tmp_path / "scaling.json").read_text())
  got = {(r["layout"], r["method"]): r["points_mean"] for r in rows}
  assert got == {("grid", "act"): 0.0, ("grid", "egomimic_no_human"): 1 / 3,
                 ("grid", "egomimic"): 0.0, ("random_s1", "act"): 2 / 3,
                 ("random_s1", "egomimic_no_human"): 4 / 3, ("random_s1", "egomimic"): 4.0}
  table = paths["table"].read_text()
  assert "| egomimic | 0.57 | 0.28 | 4.00" in table and table.count("random_s1") == 3
  if paths["png"] is not None:  # with matplotlib (the `plots` extra): one curve per layout
    assert set(paths["pngs"]) == {"grid", "random_s1"}
    assert paths["pngs"]["random_s1"] == tmp_path / "scaling_random_s1.png"
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in paths["pngs"].values())


def _raw(tmp_path, robot_s, human_s):
  return (robot_folder(tmp_path / "robot", robot_s), human_folder(tmp_path / "aria", human_s))


def test_plan_builds_every_dataset_once_in_child_processes(tmp_path, monkeypatch):
  """--build_parallel: the three datasets (robot 2 h, robot 3 h, human 1 h) go to
  train_processes.Background at once, each once although two runs read it."""
  from data_pipelines import build
  from experiments import train_processes
  from train_setup import config

  robot, aria = _raw(tmp_path, [1800.0] * 6, [1800.0] * 2)
  built, seen = [], {}

  def fake_build(subset, data_dir, task, embodiment, options):  # what the child would do
    pattern = "*.hdf5" if embodiment == "robot" else "*_episode.json"
    built.append((pathlib.Path(data_dir).name, len(list(pathlib.Path(subset).glob(pattern)))))
    build.dataset_dir(data_dir, task, embodiment).mkdir(parents=True)

  class FakeBackground:
    def __init__(self, jobs, processes=1, verb="", required=False, niceness=0):
      seen.update(processes=processes, verb=verb, required=required, labels=[j[0] for j in jobs])
      self.jobs = jobs

    def wait(self):
      for _, _, target, args in self.jobs:
        target(*args)

    def stop(self):
      seen["stopped"] = True

  monkeypatch.setattr(scaling, "_build", fake_build)
  monkeypatch.setattr(train_processes, "Background", FakeBackground)
  runs = scaling.plan(config("egomimic", steps=2), tmp_path / "out", robot, aria, 2.0, 1.0,
                      [0.0, 0.5, 1.0], [0], build_parallel=3)
  assert seen["labels"] == ["robot_2h", "robot_3h", "human_0p5h", "human_1h"]
  assert seen["processes"] == 3 and seen["required"] and seen["stopped"]
  assert sorted(built) == [("human_0p5h", 1), ("human_1h", 2), ("robot_2h", 4), ("robot_3h", 6)]
  assert [(r["method"], r["robot_h"], r["human_h"]) for r in runs] == [
      ("act", 3.0, 0.0), ("egomimic_no_human", 2.0, 0.0), ("egomimic", 2.0, 0.5),
      ("egomimic", 2.0, 1.0)]
  assert runs[3]["config"].data.hand_dataset.endswith("human_1h/hand_dataset/bowl/1.0.0")
  # built now: a second plan builds nothing
  seen.clear()
  scaling.plan(config("egomimic", steps=2), tmp_path / "out", robot, aria, 2.0, 1.0,
               [0.0, 1.0], [0], build_parallel=3)
  assert "labels" not in seen


def test_only_builds_and_trains_what_its_methods_read(tmp_path, monkeypatch):
  """--only: a sitting of ACT and EgoMimic w/o human builds the two robot datasets and never opens
  the human folder; a sitting of EgoMimic builds its robot and human datasets only."""
  from data_pipelines import build
  from train_setup import config

  robot, aria = _raw(tmp_path, [1800.0] * 6, [1800.0] * 2)
  built = []

  def fake_build(subset, data_dir, task, embodiment, options):
    built.append(pathlib.Path(data_dir).name)
    build.dataset_dir(data_dir, task, embodiment).mkdir(parents=True)

  monkeypatch.setattr(scaling, "_build", fake_build)
  base = config("egomimic", steps=2)
  runs = scaling.plan(base, tmp_path / "a", robot, tmp_path / "no_such_folder", 2.0, 1.0,
                      [0.0, 1.0], [0], only=scaling.parse_only(["egomimic_no_human", "act"]))
  assert built == ["robot_2h", "robot_3h"]
  assert [r["method"] for r in runs] == ["act", "egomimic_no_human"]
  built.clear()
  runs = scaling.plan(base, tmp_path / "b", robot, aria, 2.0, 1.0, [0.0, 1.0], [0],
                      only=("egomimic",))
  assert built == ["robot_2h", "human_1h"]
  assert [(r["method"], r["human_h"]) for r in runs] == [("egomimic", 1.0)]
  assert scaling.parse_only([]) == scaling.METHODS
  with pytest.raises(ValueError, match="--only=act,mimicplay"):
    scaling.parse_only(["act", "mimicplay"])


def _sitting(root, runs, points, digest_of):
  """An experiment folder as a sitting leaves it: runs.json and the grid's evaluation."""
  root.mkdir(parents=True)
  rows = [dict(r, datasets={f"data/{d}/robot_dataset/bowl/1.1.0": digest_of[d]
                            for d in r.pop("data")}) for r in runs]
  (root / "runs.json").write_text(json.dumps(rows))
  report.write(root / "eval_default", [bowl_results(r["name"], r["method"], points[r["name"]])
                                       for r in rows], {})


def test_merge_makes_one_table_of_several_sittings(tmp_path):
  """--merge: ACT and EgoMimic w/o human from one sitting, EgoMimic from another; the shared
  0.57 h robot dataset's digests compared (the same in one case, different in the other)."""
  import types
  from train_setup import config

  act, noh, ego = (dict(r) for r in RUNS)
  act["data"], noh["data"], ego["data"] = ["robot_0p85h"], ["robot_0p57h"], ["robot_0p57h"]
  points = {"act_s0": [2, 0, 0], "nohuman_s0": [0, 1, 0], "ego_s0": [4, 2, 6]}
  _sitting(tmp_path / "a", [act, noh], points, {"robot_0p85h": "d85", "robot_0p57h": "d57"})
  _sitting(tmp_path / "b", [ego], points, {"robot_0p57h": "d57"})
  F = types.SimpleNamespace(config=config("egomimic"), episode_s=None, scene="default",
                            merge=[str(tmp_path / "a"), str(tmp_path / "b")])
  scaling.merge(F, tmp_path / "m", [("grid", 0)])
  rows = json.loads((tmp_path / "m" / "scaling.json").read_text())
  assert {r["method"]: r["points_mean"] for r in rows} == {
      "act": 2 / 3, "egomimic_no_human": 1 / 3, "egomimic": 4.0}
  sources = json.loads((tmp_path / "m" / "scaling_sources.json").read_text())
  shared = sources["datasets"]["data/robot_0p57h/robot_dataset/bowl/1.1.0"]
  assert shared["same"] and len(shared["digests"]) == 2
  (tmp_path / "b" / "runs.json").write_text(json.dumps([dict(
      RUNS[2], datasets={"data/robot_0p57h/robot_dataset/bowl/1.1.0": "other"})]))
  scaling.merge(F, tmp_path / "m2", [("grid", 0)])
  sources = json.loads((tmp_path / "m2" / "scaling_sources.json").read_text())
  assert not sources["datasets"]["data/robot_0p57h/robot_dataset/bowl/1.1.0"]["same"]
  F.merge = [str(tmp_path / "a"), str(tmp_path / "a")]  # each run in one folder only
  with pytest.raises(ValueError, match="evaluated in both"):
    scaling.merge(F, tmp_path / "m3", [("grid", 0)])
  F.merge = [str(tmp_path / "a"), str(tmp_path / "c")]
  with pytest.raises(ValueError, match=r"c/runs.json not found"):
    scaling.merge(F, tmp_path / "m3", [("grid", 0)])
  with pytest.raises(ValueError, match=r"random_s1"):  # a layout one sitting did not evaluate
    scaling.merge_inputs([tmp_path / "a"], {"random_s1": "eval_default_random_s1"})


def test_a_datasets_digest_follows_its_statistics_and_sizes_not_its_path(tmp_path):
  def built(folder, stats, num_bytes):
    folder.mkdir(parents=True)
    (folder / "norm_stats.json").write_text(json.dumps(stats))
    (folder / "dataset_info.json").write_text(json.dumps(dict(name="robot_dataset", splits=[
        dict(name="train", numBytes=str(num_bytes), shardLengths=["10", "10"])])))
    return folder

  a = scaling.dataset_digest(built(tmp_path / "a", {"mean": [1.0]}, 100))
  assert a == scaling.dataset_digest(built(tmp_path / "elsewhere", {"mean": [1.0]}, 100))
  assert a != scaling.dataset_digest(built(tmp_path / "b", {"mean": [1.0]}, 101))
  assert a != scaling.dataset_digest(built(tmp_path / "c", {"mean": [1.5]}, 100))
  assert scaling.dataset_digest(tmp_path / "unbuilt") is None


def test_the_train_steps_compile_while_the_datasets_build(tmp_path, monkeypatch):
  """compile_parallel: with the persistent cache on, each distinct program of the runs (EgoMimic
  on 0.5 h and on 1 h of human data share one) is compiled ahead, started before the builds and
  waited for after them; with nothing to build, or no cache, nothing is compiled ahead."""
  from data_pipelines import build
  from experiments import train_processes
  from train_setup import config

  robot, aria = _raw(tmp_path, [1800.0] * 6, [1800.0] * 2)
  events = []

  def fake_build(subset, data_dir, task, embodiment, options):
    events.append(("build", pathlib.Path(data_dir).name))
    build.dataset_dir(data_dir, task, embodiment).mkdir(parents=True)

  class FakeAhead:
    def __init__(self, todo, processes):
      events.append(("ahead", sorted(pathlib.Path(w).name for w in todo), processes))

    def wait(self):
      events.append(("waited",))

    def stop(self):
      events.append(("stopped",))

  monkeypatch.setattr(scaling, "_build", fake_build)
  monkeypatch.setattr(train_processes, "precompiling", FakeAhead)
  monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "cache"))
  args = (config("egomimic", steps=2), tmp_path / "out", robot, aria, 2.0, 1.0, [0.0, 0.5, 1.0],
          [0])
  scaling.plan(*args, compile_parallel=3)
  assert events[0] == ("ahead", ["act_robot3h_s0", "egomimic_no_human_robot2h_human0h_s0",
                                 "egomimic_robot2h_human0p5h_s0"], 3)
  assert [e[0] for e in events[1:]] == ["build"] * 4 + ["waited", "stopped"]
  events.clear()
  scaling.plan(*args, compile_parallel=3)  # built: nothing to overlap
  assert events == []
  monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR")
  scaling.plan(*args[:2], robot, aria, 1.0, 1.0, [0.0], [0], compile_parallel=3)
  assert events == [("build", "robot_1h")]  # robot_2h is built


def test_each_run_is_ready_once_its_own_datasets_are_built(tmp_path, monkeypatch):
  """building() with --build_parallel: the builds run beside the trainings and ready(run) turns
  True as soon as that run's datasets are built (EgoMimic w/o human before ACT, whose larger
  robot dataset is still building; EgoMimic on 0.5 h not before its human dataset), not when
  every build is done; a failed build raises from ready."""
  from data_pipelines import build
  from experiments import train_processes
  from train_setup import config

  robot, aria = _raw(tmp_path, [1800.0] * 6, [1800.0] * 2)

  class OneBuildPerPoll:  # each poll finishes the next build, in the order they were listed
    def __init__(self, jobs, processes=1, verb="", required=False, niceness=0):
      self.jobs, self.stopped = list(jobs), False

    def poll(self):
      if self.jobs:
        label, _, target, args = self.jobs.pop(0)
        if label == "human_1h":
          raise RuntimeError("human_1h: building failed")
        subset, data_dir, task, embodiment, _ = args
        build.dataset_dir(data_dir, task, embodiment).mkdir(parents=True)
      return not self.jobs

    def wait(self):
      while not self.poll():
        pass

    def stop(self):
      self.stopped = True

  monkeypatch.setattr(train_processes, "Background", OneBuildPerPoll)
  runs, jobs = scaling.planned(config("egomimic", steps=2), tmp_path / "out", robot, aria, 2.0,
                               1.0, [0.0, 0.5, 1.0], [0])
  assert [j[0] for j in jobs] == ["robot_2h", "robot_3h", "human_0p5h", "human_1h"]
  w = {r["name"]: r["workdir"] for r in runs}
  with scaling.building(runs, jobs, build_parallel=3) as ready:
    assert ready(w["egomimic_no_human_robot2h_human0h_s0"])  # robot_2h: the first poll
    assert not ready(w["egomimic_robot2h_human0p5h_s0"])  # robot_3h done now, human_0p5h not
    assert ready(w["act_robot3h_s0"])  # this poll built human_0p5h
    assert (pathlib.Path(runs[2]["config"].data.hand_dataset)).is_dir()
    with pytest.raises(RuntimeError, match="human_1h: building failed"):
      ready(w["egomimic_robot2h_human1h_s0"])
  gone = (str(tmp_path / "nowhere"), 1.0)  # nothing to build, and the dataset is not there
  runs = scaling.runs_of(config("egomimic", steps=2), tmp_path / "out", 2.0, 1.0, [0.0], [0],
                         gone, gone, {})
  with scaling.building(runs, [], build_parallel=3) as ready:
    with pytest.raises(RuntimeError, match="not there after the builds"):
      ready(runs[0]["workdir"])


def test_compile_only_needs_no_raw_folder_and_compiles_the_plans_programs(tmp_path, monkeypatch):
  """--compile_only (beside the collections): before any raw episode exists, the runs' distinct
  programs are compiled, each the program (sweep.program_key) of the run plan() makes once the
  data are there, so the trainings find them in the cache; without the cache it refuses."""
  from data_pipelines import build
  from experiments import sweep, train_processes
  from train_setup import config

  compiled = {}

  class FakeAhead:
    def __init__(self, todo, processes):
      compiled.update(processes=processes, todo=dict(todo))
      self.started = list(todo)

    def wait(self):
      pass

    def stop(self):
      pass

  monkeypatch.setattr(train_processes, "precompiling", FakeAhead)
  monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "cache"))
  base = config("egomimic", steps=2)
  n = scaling.compile_only(base, tmp_path / "out", 2.0, 1.0, [0.0, 0.5, 1.0], [0], 3)
  assert n == 3 and compiled["processes"] == 3
  assert not (tmp_path / "out" / "data").exists()  # nothing built, nothing read
  ahead = {pathlib.Path(w).name: sweep.program_key(c) for w, c in compiled["todo"].items()}
  assert sorted(ahead) == ["act_robot3h_s0", "egomimic_no_human_robot2h_human0h_s0",
                           "egomimic_robot2h_human0p5h_s0"]
  robot, aria = _raw(tmp_path, [1800.0] * 6, [1800.0] * 2)
  monkeypatch.setattr(scaling, "_build", lambda subset, data_dir, task, embodiment, options:
                      build.dataset_dir(data_dir, task, embodiment).mkdir(parents=True))
  runs = scaling.plan(base, tmp_path / "out", robot, aria, 2.0, 1.0, [0.0, 0.5, 1.0], [0])
  keys = {r["name"]: sweep.program_key(r["config"]) for r in runs}
  assert {name: keys[name] for name in ahead} == ahead
  assert keys["egomimic_robot2h_human1h_s0"] == ahead["egomimic_robot2h_human0p5h_s0"]
  monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR")
  with pytest.raises(ValueError, match="JAX_COMPILATION_CACHE_DIR"):
    scaling.compile_only(base, tmp_path / "out", 2.0, 1.0, [0.0], [0], 3)


@pytest.mark.slow
def test_the_command_on_a_smoke_collection(tmp_path):
  """experiments.scaling end to end on 2-core CPU sizes: 2 robot episodes and 1 human recording
  collected, three datasets built two at a time in child processes while the three train steps
  compile ahead into the persistent cache, ACT, EgoMimic w/o human and EgoMimic trained 4 steps
  two at a time (the evaluation compiling ahead beside them), each evaluated on the grid and on
  random placements."""
  import os
  import subprocess
  import sys

  root = pathlib.Path(__file__).resolve().parents[1]
  env = dict(os.environ, JAX_PLATFORMS="cpu")
  for embodiment, n in (("robot", 2), ("hand", 1)):
    r = subprocess.run([sys.executable, "-m", "experiments.collect", "--config=bowl.py:smoke",
                        f"--embodiment={embodiment}", f"--episodes={n}",
                        f"--out={tmp_path / embodiment}"], cwd=root, env=env,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
  # smoke episodes count 16 s (robot) and 5 s (human) of collection time
  r = subprocess.run([sys.executable, "-m", "experiments.scaling", "--config=bowl.py:smoke",
                      "--config.train.steps=4", f"--robot_raw={tmp_path / 'robot'}",
                      f"--hand_raw={tmp_path / 'hand'}", "--robot_hours=0.0045",
                      "--extra_hours=0.0045", "--human_hours=0,0.0015",
                      "--layouts=grid,random:1", "--episodes=1", "--episode_s=1",
                      "--build_parallel=2", "--parallel=2", "--videos=0",
                      f"--out={tmp_path / 'out'}"],
                     cwd=root, env=dict(env, JAX_COMPILATION_CACHE_DIR=str(tmp_path / "cache"),
                                        JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0"),
                     capture_output=True, text=True, timeout=1500)
  assert r.returncode == 0, r.stderr[-3000:]
  for run in ("act_robot0p009h_s0", "egomimic_no_human_robot0p0045h_human0h_s0",
              "egomimic_robot0p0045h_human0p0015h_s0"):
    log = tmp_path / "out" / "runs" / run / "precompile.log"
    assert "compiled policy in" in log.read_text(), log.read_text()[-2000:]
  log = (tmp_path / "out" / "compile_eval.log").read_text()
  assert "evaluation program(s)" in log, log[-2000:]
  rows = json.loads((tmp_path / "out" / "scaling.json").read_text())
  got = sorted((x["layout"], x["method"], x["robot_hours"], x["human_hours"]) for x in rows)
  assert got == sorted((layout, m, rh, hh) for layout in ("grid", "random_s1")
                       for m, rh, hh in (("act", 0.009, 0.0), ("egomimic_no_human", 0.004, 0.0),
                                         ("egomimic", 0.004, 0.001)))
  random_eval = json.loads((tmp_path / "out" / "eval_default_random_s1" / "summary.json")
                           .read_text())
  assert random_eval["info"]["layout"] == "random" and random_eval["info"]["seed"] == 1
  trained = json.loads((tmp_path / "out" / "runs.json").read_text())
  assert len(trained) == 3 and all(all(r["datasets"].values()) for r in trained)
  # the folder as one sitting of a merge: the same table
  r = subprocess.run([sys.executable, "-m", "experiments.scaling", "--config=bowl.py:smoke",
                      f"--merge={tmp_path / 'out'}", "--layouts=grid,random:1", "--episode_s=1",
                      f"--out={tmp_path / 'merged'}"], cwd=root, env=env, capture_output=True,
                     text=True, timeout=600)
  assert r.returncode == 0, r.stderr[-3000:]
  assert json.loads((tmp_path / "merged" / "scaling.json").read_text()) == rows
