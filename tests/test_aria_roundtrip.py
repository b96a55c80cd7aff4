"""Writers and readers of the Aria MPS formats agree (synthetic recordings, no fixtures needed)."""

import dataclasses
import json

import numpy as np
import pytest

from data_pipelines import aria
from egomimic_jax import atomic_file
from data_pipelines.aria.synthetic import aria_rgb_calibration as rgb_camera
from data_pipelines.aria.synthetic import hand_tracks, head_trajectory

def test_trajectory_round_trip(tmp_path):
  traj = head_trajectory()
  path = aria.write_trajectory(tmp_path / "closed_loop_trajectory.csv", traj)
  back = aria.read_closed_loop_trajectory(path)
  np.testing.assert_array_equal(back.tracking_timestamp_us, traj.tracking_timestamp_us)
  np.testing.assert_array_equal(back.utc_timestamp_ns, traj.utc_timestamp_ns)
  np.testing.assert_allclose(back.T_world_device, traj.T_world_device, atol=1e-6)
  np.testing.assert_allclose(back.device_linear_velocity, traj.device_linear_velocity, atol=1e-6)
  np.testing.assert_allclose(back.angular_velocity_device, traj.angular_velocity_device, atol=1e-6)
  np.testing.assert_allclose(back.gravity_world, traj.gravity_world)
  np.testing.assert_allclose(back.quality_score, traj.quality_score, rtol=1e-5)
  np.testing.assert_array_equal(back.frame_uid, traj.frame_uid)
  header = path.read_text().splitlines()[0].split(",")
  assert header[:3] == ["graph_uid", "tracking_timestamp_us", "utc_timestamp_ns"]
  assert header[-1] == "quality_score" and len(header) == 20


def test_trajectory_from_poses_velocities():
  traj = head_trajectory()
  # Device moves +0.3 m/s along world x at the start, when yaw and pitch are small.
  R0 = traj.T_world_device[1, :3, :3]
  np.testing.assert_allclose(R0 @ traj.device_linear_velocity[1], [0.3, 0.1, 0.0], atol=2e-3)
  # Angular velocity about the world z (yaw rate 0.8 rad/s at t=0) seen in the device frame.
  np.testing.assert_allclose((R0 @ traj.angular_velocity_device[1])[2], 0.8, atol=1e-2)


def test_open_loop_round_trip(tmp_path):
  traj = head_trajectory()
  op = dataclasses.replace(traj, kind="open_loop", frame_uid=np.full(len(traj), "session-1"))
  path = aria.write_trajectory(tmp_path / "open_loop_trajectory.csv", op)
  assert path.read_text().startswith(
      "tracking_timestamp_us,utc_timestamp_ns,session_uid,tx_odometry_device")
  back = aria.read_open_loop_trajectory(path)
  np.testing.assert_allclose(back.T_world_device, op.T_world_device, atol=1e-6)
  assert back.frame_uid[0] == "session-1"


@pytest.mark.parametrize("version", [1, 2])
def test_wrist_and_palm_round_trip(tmp_path, version):
  poses, _ = hand_tracks()
  if version == 1:
    poses = aria.WristAndPalmPoses(poses.tracking_timestamp_us, poses.confidence, poses.wrist_device,
                                   poses.palm_device)
  path = aria.write_wrist_and_palm_poses(tmp_path / "wrist_and_palm_poses.csv", poses)
  back = aria.read_wrist_and_palm_poses(path)
  assert back.version == version
  np.testing.assert_array_equal(back.valid, poses.valid)
  np.testing.assert_allclose(back.confidence[poses.valid], poses.confidence[poses.valid], rtol=1e-5)
  v = poses.valid[..., None]
  np.testing.assert_allclose(back.wrist_device, np.where(v, poses.wrist_device, 0), atol=1e-6)
  np.testing.assert_allclose(back.palm_device, np.where(v, poses.palm_device, 0), atol=1e-6)
  if version == 2:
    np.testing.assert_allclose(back.palm_normal_device, np.where(v, poses.palm_normal_device, 0),
                               atol=1e-6)
  # A missing hand is written as MPS writes it: confidence -1 and zeros.
  k = int(np.flatnonzero(~poses.valid[:, 0])[0])
  row = path.read_text().splitlines()[k + 1].split(",")
  assert row[1:8] == ["-1", "0", "0", "0", "0", "0", "0"]
  assert len(row) == (27 if version == 2 else 15)


@pytest.mark.parametrize("version", [1, 2])
def test_hand_tracking_results_round_trip(tmp_path, version):
  _, res = hand_tracks()
  if version == 1:
    res = aria.HandTrackingResults(res.tracking_timestamp_us, res.confidence, res.landmarks_device,
                                   res.T_device_wrist)
  path = aria.write_hand_tracking_results(tmp_path / "hand_tracking_results.csv", res)
  back = aria.read_hand_tracking_results(path)
  assert back.version == version
  assert len(path.read_text().splitlines()[0].split(",")) == (1 + 2 * 64 + 14 + 12 * (version == 2))
  v = res.valid
  np.testing.assert_array_equal(back.valid, v)
  np.testing.assert_allclose(back.landmarks_device[v], res.landmarks_device[v], atol=1e-6)
  np.testing.assert_allclose(back.T_device_wrist[v], res.T_device_wrist[v], atol=1e-5)
  np.testing.assert_array_equal(back.T_device_wrist[~v], np.tile(np.eye(4), (int((~v).sum()), 1, 1)))


def test_device_calibration_round_trip(tmp_path):
  cams = [rgb_camera(), aria.CameraCalibration(
      "camera-slam-left", "FisheyeRadTanThinPrism",
      np.arange(15) * 0.01 + np.r_[240, 320, 240, [0] * 12],
      np.eye(4), (640, 480))]
  path = aria.write_device_calibration(tmp_path / "dev_device_calibration.json", cams)
  doc = json.loads(path.read_text())
  assert doc["ImageSizes"] == [[1408, 1408], [640, 480]]
  quat = doc["CameraCalibrations"][0]["T_Device_Camera"]["UnitQuaternion"]
  assert quat[0] == pytest.approx(0.9411611597) and len(quat[1]) == 3
  back = aria.read_device_calibration(path)
  for cam in cams:
    got = back[cam.label]
    np.testing.assert_array_equal(got.params, cam.params)
    np.testing.assert_allclose(got.T_device_camera, cam.T_device_camera, atol=1e-12)
    assert got.image_size == cam.image_size


def test_rescale_keeps_pixel_centers():
  cam = rgb_camera()
  half = cam.rescaled(704, 704)
  assert half.params[0] == pytest.approx(cam.params[0] / 2)
  np.testing.assert_allclose(half.params[1:3], (cam.params[1:3] + 0.5) / 2 - 0.5)
  np.testing.assert_array_equal(half.params[3:], cam.params[3:])
  with pytest.raises(ValueError, match="isotropic"):
    cam.rescaled(704, 500)


def test_rgb_video_round_trip(tmp_path):
  n, h, w = 8, 48, 64
  frames = np.zeros((n, h, w, 3), np.uint8)
  frames[..., 0] = np.linspace(0, 255, w).astype(np.uint8)
  frames[..., 1] = np.arange(n)[:, None, None] * 20
  t_ns = 5_000_000_000 + np.arange(n) * 33_333_333
  aria.write_rgb_video(tmp_path / "rec.mp4", frames, t_ns)
  assert (tmp_path / "rec_rgb_timestamps.csv").read_text().splitlines()[:2] == [
      "frame_index,capture_timestamp_ns", "0,5000000000"]
  src = aria.VideoRgbSource(tmp_path / "rec.mp4")
  assert len(src) == n and src.image_size == (w, h)
  np.testing.assert_array_equal(src.capture_timestamp_ns, t_ns)
  got = dict(src.frames())
  assert sorted(got) == list(range(n))
  for i in range(n):
    assert np.abs(got[i].astype(int) - frames[i]).mean() < 4  # mp4v is lossy
  np.testing.assert_array_equal(src.frame(3), got[3])


def test_failed_writes_leave_nothing(tmp_path):
  with pytest.raises(RuntimeError):
    with atomic_file.atomic_path(tmp_path / "a.csv") as tmp:
      tmp.write_text("half")
      raise RuntimeError("interrupted")
  with pytest.raises(RuntimeError):
    with aria.RgbVideoWriter(tmp_path / "v.mp4") as w:
      w.write(np.zeros((16, 16, 3), np.uint8), 1)
      raise RuntimeError("interrupted")
  with pytest.raises(ValueError):
    aria.write_wrist_and_palm_poses(tmp_path / "w.csv", aria.WristAndPalmPoses(
        np.arange(3), np.ones((3, 2)), np.zeros((2, 2, 3)), np.zeros((3, 2, 3))))
  assert list(tmp_path.iterdir()) == []


def test_atomic_files_get_the_permissions_of_a_plain_write(tmp_path):
  plain = tmp_path / "plain.txt"
  plain.write_text("x")
  atomic = atomic_file.write_text_atomic(tmp_path / "atomic.txt", "x")
  assert atomic.stat().st_mode & 0o777 == plain.stat().st_mode & 0o777
  assert atomic_file.write_json_atomic(tmp_path / "a.json", {"a": [1]}).read_text() == (
      '{\n "a": [\n  1\n ]\n}\n')


def test_write_and_load_whole_recording(tmp_path):
  traj = head_trajectory()
  poses, results = hand_tracks()
  n = 20
  t_ns = 5_000_000_000 + np.round(np.arange(n) * 1e9 / 30).astype(np.int64)
  frames = np.full((n, 64, 64, 3), 128, np.uint8)
  layout = aria.write_mps_recording(tmp_path, "sim_0001", trajectory=traj, cameras=[rgb_camera(64)],
                                    wrist_and_palm=poses, hand_tracking=results, frames_rgb=frames,
                                    capture_timestamp_ns=t_ns)
  assert layout.mps_dir == tmp_path / "mps_sim_0001_vrs"
  rec = aria.load_mps_recording(tmp_path / "mps_sim_0001_vrs")
  assert rec.name == "sim_0001" and rec.paths.slam_dir.name == "slam"
  assert len(rec.trajectory) == len(traj) and rec.wrist_and_palm.version == 2
  assert rec.hand_tracking.version == 2 and len(rec.rgb) == n
  assert isinstance(rec.rgb, aria.VideoRgbSource)
  assert rec.rgb_calibration.image_size == (64, 64)
  np.testing.assert_allclose(rec.rgb_calibration.params, rgb_camera(64).params)
  # Calibrated at 1408 but recorded at 64: the loader rescales.
  aria.write_device_calibration(layout.device_calibration, [rgb_camera(1408)])
  rec = aria.load_mps_recording(layout.mps_dir)
  np.testing.assert_allclose(rec.rgb_calibration.params, rgb_camera(64).params)
