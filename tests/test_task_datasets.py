"""The robot and hand datasets of the laundry and groceries tasks: one builder config per task, an
episode of another task skipped, the build command taking the task from a config or its name."""

import json

import numpy as np
import pytest
import tensorflow_datasets as tfds

import hand_recordings as hr
import robot_collection as rc
from data_pipelines import build, hand_dataset, robot_dataset
from data_pipelines.episode_dataset import TASKS


def test_every_task_has_a_robot_and_a_hand_config():
  assert set(TASKS) == {"bowl", "laundry", "groceries"}
  for builder in (robot_dataset.RobotDataset, hand_dataset.HandDataset):
    assert {c.name: c.task for c in builder.BUILDER_CONFIGS} == {t: t for t in TASKS}
  assert build.resolve_task("laundry.py") == "laundry"
  assert build.resolve_task("laundry.py:smoke") == "laundry"
  assert build.resolve_task("groceries.py:smoke") == "groceries"
  assert build.resolve_task("groceries") == "groceries"


def _collection(folder, task: str) -> dict:
  """Two train episodes and one validation episode of `task`, one bowl episode among them."""
  folder.mkdir(parents=True)
  (t0, t1, other), (val,) = rc.names(3, 1)
  for i, name in enumerate((t0, t1, val)):
    rc.write_episode(folder / name, seed=i, task=task, episode_s=0.6)
  rc.write_episode(folder / other, seed=7, task="bowl")
  rc.write_calibration(folder / "calibration.json")
  return {"train": [t0, t1], "validation": [val], "other": other}


@pytest.mark.parametrize("task,config", [("laundry", "laundry.py"), ("groceries", "groceries.py")])
def test_cli_builds_the_task_and_skips_other_tasks(tmp_path, capsys, task, config):
  names = _collection(tmp_path / "c", task)
  args = [f"--config={config}", f"--robot={tmp_path / 'c'}", f"--out={tmp_path / 'o'}"]
  assert build.main(args) == 0
  text = capsys.readouterr().out
  out = json.loads(text[text.rindex("\n{") + 1:])
  d = build.dataset_dir(tmp_path / "o", task)
  assert out["dataset_dir"] == str(d) and out["task"] == task
  assert out["episodes_read"] == 3 and out["episodes_skipped"] == 1
  saved = json.loads((d / build.REPORT).read_text())
  assert saved["skipped"][0]["file"] == names["other"]
  assert "attrs/task" in saved["skipped"][0]["error"] and repr(task) in saved["skipped"][0]["error"]
  ds = tfds.data_source(f"robot_dataset/{task}", data_dir=str(tmp_path / "o"), split="train")
  assert len(ds) == 2 * rc.T
  assert {int(ds[i]["episode_id"]) for i in range(len(ds))} == {
      robot_dataset.episode_id(n) for n in names["train"]}
  assert ds[0]["joint_actions"].shape == (100, 14)
  assert (d / build.NORM_STATS).is_file() and (d / "calibration.json").is_file()


def test_hand_dataset_of_a_task_keeps_its_recordings_only(tmp_path):
  (train, other), (val,) = hr.names(2, 1)
  laundry = dict(hr.METADATA, task="laundry")
  hr.write_recording(tmp_path / "aria", train, seed=0, metadata=laundry)
  hr.write_recording(tmp_path / "aria", val, seed=1, offset=0.2, metadata=laundry)
  hr.write_recording(tmp_path / "aria", other, seed=2, metadata=hr.METADATA)  # a bowl recording
  report = build.build(tmp_path / "aria", tmp_path / "tfds", "laundry", progress=False,
                       embodiment="hand", image_hw=hr.HW)
  assert report["episodes_read"] == 2 and report["episodes_skipped"] == 1
  assert report["skipped"][0]["file"] == f"mps_{other}_vrs"
  assert "task" in report["skipped"][0]["error"] and "'laundry'" in report["skipped"][0]["error"]
  ds = tfds.data_source("hand_dataset/laundry", data_dir=str(tmp_path / "tfds"), split="train")
  assert len(ds) > 0 and ds[0]["images"]["head"].shape == (*hr.HW, 3)
  assert np.isfinite(ds[0]["pose_actions"]).all()
