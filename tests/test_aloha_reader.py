"""ALOHA episode reader: layout, proprioception frame, head-frame matching, and bad files."""

import json

import h5py
import numpy as np
import pytest

from data_pipelines.aloha import hdf5_writer, reader
from data_pipelines.aloha.rig_calibration import read_rig_calibration
from data_pipelines.errors import RecordingError
from egomimic_jax.data import schema
from egomimic_jax.robots import viperx
from robot_collection import HEAD_HW, STEP_NS, T, T_LEFT, WRIST_HW, write_calibration
from robot_collection import write_episode as _write_episode


def write_episode(path, **kw):
  """A synthetic episode with a scene attribute (the reader returns attributes as written)."""
  return _write_episode(path, scene=dict(toy="duck"), **kw)


@pytest.fixture
def episode(tmp_path):
  return write_episode(tmp_path / "episode_000000.hdf5")


@pytest.fixture
def calibration(tmp_path):
  return read_rig_calibration(write_calibration(tmp_path / "calibration.json"))


def test_layout_and_shapes(episode, calibration):
  ep = reader.read_episode(episode, calibration=calibration)
  assert ep.num_steps == T and ep.qpos.shape == ep.qvel.shape == ep.action.shape == (T, 14)
  assert ep.qpos.dtype == np.float32 and ep.timestamp_ns.dtype == np.int64
  assert ep.images[reader.HEAD].shape == (18, *HEAD_HW, 3)  # 3 frames per 5 steps
  assert ep.images[reader.WRISTS[1]].shape == (T, *WRIST_HW, 3)
  assert ep.head_hw == HEAD_HW and ep.wrist_hw == WRIST_HW
  assert ep.attrs["task"] == "bowl" and ep.attrs["scene"] == {"toy": "duck"}
  assert ep.attrs["control_hz"] == 50.0
  lazy = reader.read_episode(episode, images=False)
  assert lazy.images is None
  np.testing.assert_array_equal(reader.read_images(episode, reader.HEAD, slice(2, 4)),
                                ep.images[reader.HEAD][2:4])


def test_head_frames_latest_at_or_before_each_step(episode):
  ep = reader.read_episode(episode, images=False)
  # Frames at steps 0, 2, 3, 5, 7, 8, ...: step 1 still sees frame 0 (step 0), step 4 frame 2.
  np.testing.assert_array_equal(ep.head_index[:10], [0, 0, 1, 2, 2, 3, 3, 4, 5, 5])
  frame_ns = ep.head_timestamp_ns[ep.head_index]
  assert np.all(frame_ns <= ep.timestamp_ns) and ep.head_valid.all()
  assert np.all(ep.timestamp_ns - frame_ns < 1e9 / 30)


def test_head_matching_before_first_frame_and_after_a_gap():
  index, valid = reader.match_head_frames([0, 10, 20, 30, 150, 200], [10, 20, 60],
                                          max_lag_ns=100)
  np.testing.assert_array_equal(index, [0, 0, 1, 1, 2, 2])
  np.testing.assert_array_equal(valid, [False, True, True, True, True, False])


def test_proprio_tcp_in_head_camera_frame(calibration):
  q = np.zeros((1, 14), np.float32)
  # At zero joints every link frame is aligned with the base: the TCP is the sum of the offsets.
  tcp_base = viperx.LINK_OFFSETS.sum(0) + viperx.TCP_OFFSET
  np.testing.assert_allclose(tcp_base, [0.529294, 0.0, 0.42705])
  p = reader.robot_proprio(q, calibration)
  assert p.shape == (1, schema.ROBOT_PROPRIO) and p.dtype == np.float32
  np.testing.assert_array_equal(p[0, :14], 0)
  np.testing.assert_allclose(p[0, 14:17], [-0.2 + 0.529294, 0.1, 0.9 - 0.42705], atol=1e-6)
  np.testing.assert_allclose(p[0, 17:20], [0.2 + 0.529294, 0.1, 0.9 - 0.42705], atol=1e-6)


def test_proprio_arms_use_their_own_joints(calibration):
  q = np.zeros((1, 14), np.float32)
  q[0, 7] = np.pi / 2  # right waist: the right TCP swings to base +y, the left stays
  p = reader.robot_proprio(q, calibration)
  np.testing.assert_allclose(p[0, 14:17], [-0.2 + 0.529294, 0.1, 0.47295], atol=1e-5)
  np.testing.assert_allclose(p[0, 17:20], [0.2, 0.1 - 0.529294, 0.47295], atol=1e-5)


def test_without_timestamps_steps_follow_control_hz(episode, tmp_path):
  path = write_episode(tmp_path / "aloha.hdf5", head_offsets=range(5))  # head frame every step
  with h5py.File(path, "a") as f:
    del f[reader.TIMESTAMP], f[reader.HEAD_TIMESTAMP]
  ep = reader.read_episode(path, images=False)
  np.testing.assert_array_equal(ep.timestamp_ns, np.arange(T) * STEP_NS)
  np.testing.assert_array_equal(ep.head_index, np.arange(T))


@pytest.mark.parametrize("hz", ["fifty", 0.0, -50.0, float("nan")])
def test_bad_control_rate_without_timestamps(tmp_path, hz):
  path = write_episode(tmp_path / "aloha.hdf5", head_offsets=range(5))
  with h5py.File(path, "a") as f:
    del f[reader.TIMESTAMP], f[reader.HEAD_TIMESTAMP]
    f.attrs["control_hz"] = hz
  expect_error(path, "attrs/control_hz", contains="expected a positive number (Hz)")


def expect_error(path, field, *, contains="", calibration=None):
  with pytest.raises(RecordingError) as e:
    reader.read_episode(path, calibration=calibration)
  assert e.value.path == str(path) and e.value.field == field, str(e.value)
  assert str(path) in str(e.value) and field in str(e.value) and contains in str(e.value)
  return e.value


def test_missing_dataset(episode):
  with h5py.File(episode, "a") as f:
    del f[reader.QVEL]
  expect_error(episode, reader.QVEL, contains="no such dataset")


def test_renamed_dataset_names_what_is_there(episode):
  with h5py.File(episode, "a") as f:
    f.move(reader.QPOS, "/observations/joint_positions")
  err = expect_error(episode, reader.QPOS)
  assert "joint_positions" in err.found


def test_truncated_file(episode):
  data = episode.read_bytes()
  episode.write_bytes(data[:len(data) - 1000])
  err = expect_error(episode, "file", contains="complete HDF5")
  assert "truncated" in err.found


def test_not_hdf5_and_absent(tmp_path):
  junk = tmp_path / "junk.hdf5"
  junk.write_bytes(b"not an hdf5 file" * 10)
  expect_error(junk, "file")
  expect_error(tmp_path / "absent.hdf5", "file")


@pytest.mark.parametrize("key", [reader.TIMESTAMP, reader.HEAD_TIMESTAMP])
def test_non_monotonic_timestamps(episode, key):
  with h5py.File(episode, "a") as f:
    f[key][5] = f[key][3]
  expect_error(episode, key, contains="strictly increasing")


@pytest.mark.parametrize("key", [reader.ACTION, reader.QVEL, reader.WRISTS[0], reader.TIMESTAMP,
                                 reader.HEAD_TIMESTAMP])
def test_count_mismatch(episode, key):
  with h5py.File(episode, "a") as f:
    f[key].resize(f[key].shape[0] - 1, axis=0)
  expect_error(episode, key, contains="shape")


def test_wrong_dtype_and_width(episode):
  with h5py.File(episode, "a") as f:
    q = f[reader.QPOS][:]
    del f[reader.QPOS]
    f[reader.QPOS] = q.astype(np.int32)
  expect_error(episode, reader.QPOS, contains="float dtype")
  with h5py.File(episode, "a") as f:
    del f[reader.QPOS]
    f[reader.QPOS] = q[:, :12]
  expect_error(episode, reader.QPOS, contains=f"({T}, 14)")


def test_non_finite_joints(episode):
  with h5py.File(episode, "a") as f:
    f[reader.ACTION][7, 3] = np.nan
  expect_error(episode, reader.ACTION, contains="row 7")


def test_head_size_must_match_calibration(episode, tmp_path):
  cal = read_rig_calibration(write_calibration(
      tmp_path / "cal.json", head_camera=dict(model="pinhole", height=24, width=32,
                                              K=[[5.0, 0, 16], [0, 5.0, 12], [0, 0, 1]])))
  expect_error(episode, reader.HEAD, contains="24 x 32", calibration=cal)


def test_calibration_errors(tmp_path):
  bad_T = T_LEFT.copy()
  bad_T[:3, :3] *= 2
  cases = [(dict(T_camera_base_right=bad_T.tolist()), "T_camera_base_right", "rigid transform"),
           (dict(T_camera_base_left=[[1, 0], [0, 1]]), "T_camera_base_left", "4 x 4"),
           (dict(head_camera=dict(model="fisheye624")), "head_camera.model", "pinhole")]
  for override, field, contains in cases:
    path = write_calibration(tmp_path / "c.json", **override)
    with pytest.raises(RecordingError) as e:
      read_rig_calibration(path)
    assert e.value.field == field and contains in str(e.value) and str(path) in str(e.value)
  obj = json.loads(write_calibration(tmp_path / "c.json").read_text())
  del obj["T_camera_base_left"]
  (tmp_path / "c.json").write_text(json.dumps(obj))
  with pytest.raises(RecordingError, match="T_camera_base_left: expected a key"):
    read_rig_calibration(tmp_path / "c.json")
  (tmp_path / "c.json").write_text("{")
  with pytest.raises(RecordingError, match="file: expected a JSON object"):
    read_rig_calibration(tmp_path / "c.json")
