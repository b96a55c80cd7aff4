"""data.source=sim: the smoke variant's first run collects and builds its datasets, later runs
reuse them. The logic with stand-in collectors and builder (fast); the real first run of
`experiments.cotrain --config=bowl.py:smoke`, collection to checkpoint (slow)."""

import json
import pathlib
import subprocess
import sys

import pytest

import robot_collection as rc
from data_pipelines import build as build_lib
from experiments import sim_data, train_processes
from experiments.configs import bowl


class _Recorder:
  """Stand-ins for collect_robot, collect_hand and build that record their calls; build makes
  the dataset folder, as the real one does at its end."""

  def __init__(self):
    self.calls, self.seeds = [], []

  def collect_robot(self, config, out, episodes):
    self.calls.append(("robot", pathlib.Path(out), episodes))
    self.seeds.append(config.seed)

  def collect_robot_writing(self, config, out, episodes):
    """collect_robot, and real episode files written, for the real build."""
    self.collect_robot(config, out, episodes)
    rc.write_collection(pathlib.Path(out), corrupt=False)

  def collect_hand(self, config, out, episodes):
    self.calls.append(("hand", pathlib.Path(out), episodes))
    self.seeds.append(config.seed)

  def build(self, source, out, task, embodiment, **options):
    self.calls.append(("build", embodiment, pathlib.Path(source), options))
    build_lib.dataset_dir(out, task, embodiment).mkdir(parents=True)

  def kwargs(self, background=False):
    return dict(collect_robot=self.collect_robot, collect_hand=self.collect_hand, build=self.build,
                background=background)


def _config(tmp_path, method):
  c = bowl.get_config("smoke")
  c.method = method
  c.data.sim.root = str(tmp_path)
  return c


def test_other_sources_are_left_alone(tmp_path):
  c = _config(tmp_path, "act")
  c.data.source = "synthetic"
  assert sim_data.resolve(c, **_Recorder().kwargs()) is c


def test_a_robot_only_method_collects_and_builds_robot_data_once(tmp_path):
  c = _config(tmp_path, "act")
  rec = _Recorder()
  out = sim_data.resolve(c, **rec.kwargs())
  root = tmp_path / "bowl"
  assert rec.calls == [("robot", root / "robot", 4), ("build", "robot", root / "robot", {})]
  assert out.data.source == "tfds" and c.data.source == "sim"  # a copy; the config is untouched
  assert out.data.robot_dataset == str(build_lib.dataset_dir(root / "tfds", "bowl", "robot"))
  assert out.data.hand_dataset == ""
  again = _Recorder()
  assert sim_data.resolve(c, **again.kwargs()).data.robot_dataset == out.data.robot_dataset
  assert again.calls == []  # reused as it is


def test_a_method_with_human_data_also_records_and_builds_the_hand_dataset(tmp_path):
  c = _config(tmp_path, "egomimic")
  rec = _Recorder()
  out = sim_data.resolve(c, **rec.kwargs())
  root = tmp_path / "bowl"
  assert [x[:2] for x in rec.calls] == [("robot", root / "robot"), ("build", "robot"),
                                        ("hand", root / "aria"), ("build", "hand")]
  assert rec.calls[2][2] == 4
  assert rec.calls[3][3] == {"image_hw": tuple(c.data.head_hw), "point": "palm"}
  assert out.data.hand_dataset == str(build_lib.dataset_dir(root / "tfds", "bowl", "hand"))


def test_every_training_seed_shares_the_collections_made_at_the_data_seed(tmp_path):
  c = _config(tmp_path, "egomimic")
  c.seed = 5  # a sweep's second training seed
  rec = _Recorder()
  sim_data.resolve(c, **rec.kwargs())
  assert rec.seeds == [0, 0]  # data.sim.seed, not the training seed
  c.seed = 0
  again = _Recorder()
  sim_data.resolve(c, **again.kwargs())
  assert again.calls == []


def test_data_collected_with_other_settings_are_refused_not_reused(tmp_path):
  """Human recordings made with one hand-tracking noise do not serve a config that asks for
  another (the datasets are already built: nothing would otherwise look at them)."""
  from experiments import collection_settings

  c = _config(tmp_path, "egomimic")
  root = tmp_path / "bowl"
  collection_settings.check(root / "aria", sim_data.collection_config(c), "hand", write=True)
  sim_data.resolve(c, **_Recorder().kwargs())
  c.collect.hand.tracking_noise = 0.01
  with pytest.raises(ValueError, match=r"aria/collection.json: the hand episodes .*"
                                       r"hand.tracking_noise: recorded 0.004"):
    sim_data.resolve(c, **_Recorder().kwargs())
  robot_only = _config(tmp_path, "act")  # its human recordings are not looked at
  robot_only.collect.hand.tracking_noise = 0.01
  assert sim_data.resolve(robot_only, **_Recorder().kwargs()).data.source == "tfds"


def test_human_recordings_of_the_new_scene_sit_beside_the_default_ones(tmp_path):
  """The paper's new-scene test: recordings in the new scene are collected and built in their own
  folders, and the robot collection of the default-scene runs is reused."""
  c = _config(tmp_path, "egomimic")
  sim_data.resolve(c, **_Recorder().kwargs())
  c.collect.hand.scene_variant = "new"
  rec = _Recorder()
  out = sim_data.resolve(c, **rec.kwargs())
  root = tmp_path / "bowl"
  assert [x[:2] for x in rec.calls] == [("hand", root / "aria_new"), ("build", "hand")]
  assert out.data.hand_dataset == str(build_lib.dataset_dir(root / "tfds_new", "bowl", "hand"))
  assert out.data.robot_dataset == str(build_lib.dataset_dir(root / "tfds", "bowl", "robot"))
  assert not sim_data.needs_collection(c)


def test_a_built_dataset_of_fewer_episodes_than_asked_for_is_refused(tmp_path):
  c = _config(tmp_path, "act")
  out = sim_data.resolve(c, **_Recorder().kwargs())
  report = pathlib.Path(out.data.robot_dataset) / build_lib.REPORT
  report.write_text(json.dumps({"episodes_read": 3, "episodes_skipped": 1}))
  assert sim_data.resolve(c, **_Recorder().kwargs()).data.robot_dataset == out.data.robot_dataset
  c.data.sim.robot_episodes = 3  # fewer: the build read the folder's 4
  sim_data.resolve(c, **_Recorder().kwargs())
  c.data.sim.robot_episodes = 6
  with pytest.raises(ValueError, match=r"build_report.json: episodes_read \+ episodes_skipped = "
                                       r"4, but data.sim.robot_episodes asks for 6; delete"):
    sim_data.resolve(c, **_Recorder().kwargs())


def test_several_hosts_need_the_datasets_built_first(tmp_path, monkeypatch):
  monkeypatch.setenv("JAX_COORDINATOR_ADDRESS", "host0:12355")
  with pytest.raises(FileNotFoundError, match="robot_dataset/bowl.*build them once first"):
    sim_data.resolve(_config(tmp_path, "act"), **_Recorder().kwargs())


def test_the_human_side_runs_beside_the_robot_collection_then_the_robot_build_in_a_child(
    tmp_path):
  """background=True: the human recordings are collected (and built) in a thread while the robot
  episodes are collected, and the real data_pipelines.build command line then builds the robot
  dataset in a second process."""
  import threading

  c = _config(tmp_path, "egomimic")
  rec = _Recorder()
  hand_started, seen = threading.Event(), []

  def collect_robot(config, out, episodes):
    seen.append(hand_started.wait(timeout=60))  # the human side began before this ended
    rec.collect_robot_writing(config, out, episodes)

  def collect_hand(config, out, episodes):
    hand_started.set()
    seen.append(threading.current_thread() is not threading.main_thread())
    rec.collect_hand(config, out, episodes)

  root = tmp_path / "bowl"
  out = sim_data.resolve(c, **dict(rec.kwargs(background=True), collect_robot=collect_robot,
                                   collect_hand=collect_hand))
  assert sorted(seen) == [True, True]
  assert sorted(x[:2] for x in rec.calls) == [("build", "hand"), ("hand", root / "aria"),
                                              ("robot", root / "robot")]
  assert [x[0] for x in rec.calls if x[0] != "robot"] == ["hand", "build"]
  assert (root / sim_data.BUILD_LOG).is_file()  # the robot build's child
  report = json.loads((pathlib.Path(out.data.robot_dataset) / "build_report.json").read_text())
  episodes = sum(len(n) for n in rc.names())
  assert report["steps"] == episodes * rc.T and report["episodes_read"] == episodes
  assert pathlib.Path(out.data.hand_dataset).is_dir()


def test_a_failure_on_the_human_side_is_raised_after_the_robot_side(tmp_path):
  c = _config(tmp_path, "egomimic")
  rec = _Recorder()

  def collect_hand(config, out, episodes):
    raise ValueError("no recorder")

  with pytest.raises(RuntimeError, match=r"the human recordings and their build failed: "
                                         r"ValueError\('no recorder'\)"):
    sim_data.resolve(c, **dict(rec.kwargs(background=True), collect_hand=collect_hand,
                               collect_robot=rec.collect_robot_writing))
  assert rec.calls[0][0] == "robot"  # the robot side went on, its build too
  assert sim_data.dataset_dirs(c)["robot"].is_dir()


def test_a_failed_child_build_is_raised_with_its_log_and_a_failure_here_stops_it(tmp_path,
                                                                                  monkeypatch):
  c = _config(tmp_path, "egomimic")
  rec = _Recorder()  # its robot collector writes nothing: the child's build fails
  with pytest.raises(RuntimeError, match=r"the robot dataset: building .* failed \(exit code "
                                         r"1\)(.|\n)*robot_build.log(.|\n)*Manual directory"):
    sim_data.resolve(c, **rec.kwargs(background=True))
  builds = []
  real = train_processes.Background

  class Recorded(real):
    def __init__(self, *a, **k):
      super().__init__(*a, **k)
      builds.append(self)

    def wait(self):
      raise KeyboardInterrupt  # stopped while waiting for the build

  monkeypatch.setattr(train_processes, "Background", Recorded)
  with pytest.raises(KeyboardInterrupt):
    sim_data.resolve(_config(tmp_path / "again", "egomimic"), **rec.kwargs(background=True))
  assert len(builds) == 1 and len(builds[0].started) == 1
  assert not builds[0].started[0].is_alive()  # not left running


@pytest.mark.slow
def test_the_smoke_configs_first_run_builds_its_data_and_trains_on_it(tmp_path):
  root = pathlib.Path(__file__).resolve().parents[1]
  cmd = [sys.executable, "-m", "experiments.cotrain", "--config=bowl.py:smoke",
         "--config.method=egomimic", f"--config.data.sim.root={tmp_path / 'sim'}",
         "--config.train.steps=10", "--config.train.checkpoint_every=10",
         f"--workdir={tmp_path / 'run'}"]
  r = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=1800)
  assert r.returncode == 0, r.stderr[-4000:]
  sim = tmp_path / "sim" / "bowl"
  assert len(list((sim / "robot").glob("episode_*.hdf5"))) == 4
  for emb in ("robot", "hand"):
    report = json.loads((build_lib.dataset_dir(sim / "tfds", "bowl", emb) / "build_report.json")
                        .read_text())
    assert report["steps"] > 0, report
  summary = (tmp_path / "run" / "summary.md").read_text()
  assert "data source: tfds" in summary, summary
  last = json.loads((tmp_path / "run" / "metrics.jsonl").read_text().splitlines()[-1])
  assert last["step"] == 10 and "hand/l1_pose" in last and "robot/l1_joints" in last


def test_the_background_setting_is_auto_on_or_off(monkeypatch):
  monkeypatch.setattr(sim_data.os, "cpu_count", lambda: 1)
  assert [sim_data._background_setting(v) for v in ("auto", "on", "off", True)] == [
      False, True, False, True]
  monkeypatch.setattr(sim_data.os, "cpu_count", lambda: 2)
  assert sim_data._background_setting("auto")
  with pytest.raises(ValueError, match="data.sim.background='yes'"):
    sim_data._background_setting("yes")
