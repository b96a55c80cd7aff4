"""Collection-time accounting of raw episodes, subsets by hours (experiments/scaling.py's data)."""

import h5py
import pytest

from data_pipelines import collection_time
from data_pipelines.errors import RecordingError
from raw_folders import human_folder, robot_folder


def test_robot_hours_and_subset(tmp_path):
  root = robot_folder(tmp_path / "robot", [1800.0, 1800.0, 1800.0, 900.0])
  eps = collection_time.robot_episodes(root)
  assert collection_time.hours(eps) == pytest.approx(1.75)
  take = collection_time.take_hours(eps, 1.0)
  assert [e.name for e in take] == ["episode_000000", "episode_000001"]
  dest = collection_time.link_subset(take, tmp_path / "sub", root, collection_time.ROBOT_SHARED)
  assert sorted(p.name for p in dest.iterdir()) == ["calibration.json", "episode_000000.hdf5",
                                                    "episode_000001.hdf5"]
  assert all(p.is_symlink() for p in dest.iterdir())
  with pytest.raises(ValueError, match=r"3 h asked for, the folder has 1.750 h"):
    collection_time.take_hours(eps, 3.0, where=str(root))


def test_human_hours_take_every_file_of_a_recording(tmp_path):
  root = human_folder(tmp_path / "aria", [21.0, 21.0, 21.0])
  eps = collection_time.hand_episodes(root)
  assert [e.seconds for e in eps] == [21.0] * 3
  take = collection_time.take_hours(eps, 45 / 3600)
  dest = collection_time.link_subset(take, tmp_path / "sub")
  names = sorted(p.name for p in dest.iterdir())
  assert names == ["episode_000000.mp4", "episode_000000_episode.json", "episode_000001.mp4",
                   "episode_000001_episode.json", "mps_episode_000000_vrs",
                   "mps_episode_000001_vrs"]


def test_missing_time_names_the_file(tmp_path):
  root = robot_folder(tmp_path / "robot", [10.0])
  with h5py.File(root / "episode_000001.hdf5", "w"):
    pass
  with pytest.raises(RecordingError, match=r"episode_000001.hdf5: attrs/collection_time_s"):
    collection_time.robot_episodes(root)


def test_unreadable_files_name_the_file(tmp_path):
  root = robot_folder(tmp_path / "robot", [10.0, 12.0])
  data = (root / "episode_000001.hdf5").read_bytes()
  (root / "episode_000001.hdf5").write_bytes(data[:len(data) // 2])
  with pytest.raises(RecordingError, match=r"episode_000001.hdf5: file: expected a complete HDF5"):
    collection_time.robot_episodes(root)
  root = human_folder(tmp_path / "human", [5.0])
  (root / "episode_000000_episode.json").write_text('{"collection_time_s": 5')
  with pytest.raises(RecordingError, match=r"episode_000000_episode.json: file: expected a JSON "
                     "object"):
    collection_time.hand_episodes(root)
