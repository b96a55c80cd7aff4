"""The readers on real Project Aria MPS sample files (shared/fixtures/aria_mps_sample)."""

import os
import pathlib
import shutil

import numpy as np
import pytest

from data_pipelines import aria
from data_pipelines.aria import rotations

FIXTURES = pathlib.Path(os.environ.get(
    "EGOMIMIC_ARIA_FIXTURES",
    pathlib.Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "aria_mps_sample"))
pytestmark = pytest.mark.skipif(not FIXTURES.is_dir(),
                                reason=f"Aria MPS sample files not found at {FIXTURES}")
SLAM = FIXTURES / "trajectory"
HANDS = FIXTURES / "hand_tracking"


@pytest.fixture(scope="module")
def closed_loop():
  return aria.read_closed_loop_trajectory(SLAM / "closed_loop_trajectory.csv")


def test_closed_loop_trajectory(closed_loop):
  t = closed_loop
  assert len(t) == 11_517
  assert t.tracking_timestamp_us.dtype == np.int64
  assert t.tracking_timestamp_us[0] == 149_202_610 and t.tracking_timestamp_us[-1] == 160_597_999
  assert np.median(np.diff(t.tracking_timestamp_us)) == pytest.approx(1000, abs=2)  # ~1 kHz
  assert t.T_world_device.shape == (11_517, 4, 4)
  R = t.T_world_device[:, :3, :3]
  np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-8)
  np.testing.assert_allclose(t.T_world_device[0, :3, 3], [0.000292, -0.006405, 0.000467])
  np.testing.assert_allclose(t.quat_xyzw_world_device[0],
                             [0.500638545, 0.496952726, -0.477400195, 0.523916109], atol=1e-9)
  np.testing.assert_allclose(t.device_linear_velocity[0], [0.038913, -0.322935, 0.242351])
  np.testing.assert_allclose(t.angular_velocity_device[0], [-0.054750, 0.052271, -0.064212])
  np.testing.assert_allclose(t.gravity_world, np.tile([0, 0, -9.81], (len(t), 1)))
  assert set(np.unique(t.quality_score)) <= {0.5, 1.0}
  assert t.utc_timestamp_ns[0] == 1_686_767_222_002_923_694
  assert set(t.frame_uid) == {"ea7288b8-b6a0-012d-8156-257aba6bd796"}
  assert t.velocity_frame == "device"


def test_trajectory_velocities_are_in_the_device_frame(closed_loop):
  # Finite differences of the poses, rotated into the device frame, agree with MPS's velocities.
  s = aria.trajectory_from_poses(closed_loop.tracking_timestamp_us, closed_loop.T_world_device)
  err = np.abs(s.device_linear_velocity - closed_loop.device_linear_velocity).mean()
  assert err < 0.1 * np.abs(closed_loop.device_linear_velocity).mean()
  err = np.abs(s.angular_velocity_device - closed_loop.angular_velocity_device).mean()
  assert err < 0.1 * np.abs(closed_loop.angular_velocity_device).mean()


def test_geo_variants_and_open_loop():
  geo = aria.read_closed_loop_trajectory(SLAM / "closed_loop_trajectory_geo_available.csv")
  plain = aria.read_closed_loop_trajectory(SLAM / "closed_loop_trajectory_geo_missing.csv")
  assert len(geo) == len(plain) == 199
  np.testing.assert_array_equal(geo.T_world_device, plain.T_world_device)
  op = aria.read_open_loop_trajectory(SLAM / "open_loop_trajectory.csv")
  assert len(op) == 11_517 and op.velocity_frame == "world"
  assert op.frame_uid[0] == "3edc41cb-c537-e828-8bf9-403e7c3afdfd"
  np.testing.assert_allclose(op.T_world_device[0, :3, 3], [-0.053693, -0.076331, -0.014770])


@pytest.mark.parametrize("name,version", [("wrist_and_palm_poses.csv", 1),
                                          ("wrist_and_palm_poses_v2.csv", 2)])
def test_wrist_and_palm_poses(name, version):
  p = aria.read_wrist_and_palm_poses(HANDS / name)
  assert len(p) == 122 and p.version == version
  assert p.tracking_timestamp_us[0] == 148_502_526 and p.tracking_timestamp_us[-1] == 160_602_528
  # Both files hold the same 6 tracked right-hand frames and no tracked left hand.
  assert p.valid.any(1).sum() == 6 and p.valid[:, 0].sum() == 0
  tracked = np.flatnonzero(p.valid[:, 1])
  np.testing.assert_array_equal(p.tracking_timestamp_us[tracked],
                                [159402529, 159502525, 159602526, 159702527, 159802527, 159902528])
  np.testing.assert_allclose(p.confidence[tracked, 1],
                             [0.996126, 0.962624, 0.857058, 0.81783, 0.637572, 0.507528])
  np.testing.assert_allclose(p.wrist_device[tracked[0], 1], [0.244013, -0.300027, -0.120015])
  np.testing.assert_allclose(p.palm_device[tracked[0], 1], [0.162831, -0.303017, -0.100652])
  assert not p.wrist_device[~p.valid].any() and not p.palm_device[~p.valid].any()
  if version == 2:
    np.testing.assert_allclose(np.linalg.norm(p.palm_normal_device[tracked, 1], axis=-1), 1, atol=1e-5)
    np.testing.assert_allclose(p.wrist_normal_device[tracked[0], 1], [0.607742, 0.236846, 0.757993])
    # The sample's untracked rows carry a stray -1 in nx_left_palm_device; it must not leak.
    assert not p.palm_normal_device[~p.valid].any()
  else:
    assert p.palm_normal_device is None


@pytest.mark.parametrize("name,version", [("hand_tracking_results_v1.csv", 1),
                                          ("hand_tracking_results_v2.csv", 2)])
def test_hand_tracking_results(name, version):
  r = aria.read_hand_tracking_results(HANDS / name)
  assert len(r) == 8 and r.version == version
  assert r.landmarks_device.shape == (8, 2, 21, 3) and r.T_device_wrist.shape == (8, 2, 4, 4)
  assert r.tracking_timestamp_us[0] == 1_762_609_162
  assert not r.valid[0, 1] and r.valid[0, 0] and r.confidence[0, 0] == pytest.approx(0.999299)
  np.testing.assert_allclose(r.landmarks_device[0, 0, 0], [0.0645316, -0.248787, 0.250952])
  # The wrist frame's origin is landmark 5 (the wrist joint).
  v = r.valid
  np.testing.assert_allclose(r.T_device_wrist[..., :3, 3][v],
                             r.landmarks_device[:, :, aria.hand_tracking_results.WRIST_LANDMARK][v])
  q = rotations.mat_to_quat_xyzw(r.T_device_wrist[0, 0, :3, :3])
  np.testing.assert_allclose(np.abs(q), np.abs([-0.184447, 0.801758, 0.436056, -0.364718]), atol=1e-5)
  np.testing.assert_array_equal(r.T_device_wrist[~v], np.tile(np.eye(4), (int((~v).sum()), 1, 1)))
  if version == 2:
    np.testing.assert_allclose(r.palm_normal_device[0, 0], [0.0767482, -0.523527, -0.848546])


def test_online_calibration_versions():
  old = aria.read_online_calibration(SLAM / "online_calibration.jsonl")
  new = aria.read_online_calibration(SLAM / "online_calibration_v1_1_0.jsonl")
  assert len(old) == 122 and len(new) == 115
  assert old.tracking_timestamp_us[0] == 148_502_610
  rgb_old, rgb_new = old.cameras[0][aria.RGB], new.cameras[0][aria.RGB]
  assert rgb_old.model == rgb_new.model == "FisheyeRadTanThinPrism"
  assert rgb_old.params.shape == rgb_new.params.shape == (15,)
  assert rgb_old.image_size == (2880, 2880)  # no ImageSizes: full-sensor resolution
  assert rgb_new.image_size == (1408, 1408)  # ImageSizes from MPS SLAM v1.1.0
  assert new.cameras[0]["camera-slam-left"].image_size == (640, 480)
  assert rgb_new.readout_time_s == pytest.approx(0.005, abs=1e-6)
  assert rgb_new.time_offset_s == pytest.approx(-0.0025, abs=1e-6)
  assert rgb_new.valid_radius == pytest.approx(1415 * 1408 / 2880)
  # The 2880 calibration rescaled to 1408 describes nearly the same camera as the 1408 one.
  scaled = rgb_old.rescaled(1408, 1408)
  np.testing.assert_allclose(scaled.params[:3], rgb_new.params[:3], rtol=0.03)
  np.testing.assert_allclose(scaled.params[3:9], rgb_new.params[3:9], atol=0.02)
  dT = np.linalg.inv(rgb_old.T_device_camera) @ rgb_new.T_device_camera
  assert np.linalg.norm(dT[:3, 3]) < 0.005
  assert rgb_new.serial_number == "0450577b730401974401100000000000"


def test_load_mps_recording_from_sample(tmp_path):
  # The sample in an MPS folder of its own, with the v2 hand file under its official name.
  mps = tmp_path / "mps_sample_vrs"
  (mps / "trajectory").mkdir(parents=True)
  shutil.copy(SLAM / "closed_loop_trajectory.csv", mps / "trajectory")
  shutil.copy(SLAM / "online_calibration_v1_1_0.jsonl", mps / "trajectory" / "online_calibration.jsonl")
  (mps / "hand_tracking").mkdir()
  shutil.copy(HANDS / "wrist_and_palm_poses_v2.csv", mps / "hand_tracking" / "wrist_and_palm_poses.csv")
  rec = aria.load_mps_recording(mps, rgb="none")
  assert rec.name == "sample" and rec.paths.slam_dir.name == "trajectory"
  assert len(rec.trajectory) == 11_517 and rec.wrist_and_palm.version == 2
  assert rec.hand_tracking is None and rec.rgb is None
  assert rec.rgb_calibration.image_size == (1408, 1408)
  with pytest.raises(aria.RecordingError, match="RGB source"):
    aria.load_mps_recording(mps, rgb="auto")
