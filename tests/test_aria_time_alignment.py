"""Poses and hands sampled at RGB frame times."""

import dataclasses

import numpy as np
import pytest

from data_pipelines import aria
from data_pipelines.aria import rotations
from data_pipelines.aria.synthetic import hand_tracks, head_trajectory


def yaw_T(yaw, p):
  q = np.stack([0 * yaw, 0 * yaw, np.sin(yaw / 2), np.cos(yaw / 2)], -1)
  return rotations.make_T(rotations.quat_xyzw_to_mat(q), p)


def test_interpolate_T_lerps_translation_and_slerps_rotation():
  t_ns = np.array([0, 1_000_000, 3_000_000])
  T = yaw_T(np.array([0.0, 1.0, 3.0]), np.array([[0, 0, 0], [1, 0, 0], [1, 2, 0.0]]))
  q = np.array([0, 250_000, 1_000_000, 2_000_000, 3_000_000, 3_000_001, -1])
  out, inside = aria.interpolate_T(t_ns, T, q)
  np.testing.assert_array_equal(inside, [True] * 5 + [False, False])
  np.testing.assert_allclose(out[[0, 2, 4]], T, atol=1e-12)
  np.testing.assert_allclose(out[1], yaw_T(np.array(0.25), np.array([0.25, 0, 0])), atol=1e-12)
  np.testing.assert_allclose(out[3], yaw_T(np.array(2.0), np.array([1, 1, 0.0])), atol=1e-12)
  np.testing.assert_allclose(out[5], T[2])
  np.testing.assert_allclose(out[6], T[0])
  _, inside = aria.interpolate_T(t_ns, T, q, max_gap_ns=1_500_000)
  np.testing.assert_array_equal(inside, [True, True, True, False, True, False, False])


def test_slerp_takes_the_short_arc():
  q0 = np.array([0, 0, np.sin(0.1), np.cos(0.1)])
  q1 = -np.array([0, 0, np.sin(0.3), np.cos(0.3)])  # same rotation as +q1
  mid = rotations.slerp_xyzw(q0, q1, 0.5)
  np.testing.assert_allclose(np.abs(mid), [0, 0, np.sin(0.2), np.cos(0.2)], atol=1e-12)


def test_interpolate_T_world_device_at_frame_times():
  traj = head_trajectory()
  frames_ns = traj.tracking_timestamp_us[0] * 1000 + np.arange(0, 2_000_000_000, 33_333_333)
  T, inside = aria.interpolate_T_world_device(traj, frames_ns)
  assert T.shape == (len(frames_ns), 4, 4) and inside[:-1].all()
  exact = np.searchsorted(traj.tracking_timestamp_us * 1000, frames_ns[0])
  np.testing.assert_allclose(T[0], traj.T_world_device[exact], atol=1e-12)
  R = T[:, :3, :3]
  np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-9)
  # A 50 ms dropout in the trajectory marks frames inside it as not inside.
  keep = np.ones(len(traj), bool)
  keep[500:550] = False
  holey = dataclasses.replace(traj, tracking_timestamp_us=traj.tracking_timestamp_us[keep],
                              T_world_device=traj.T_world_device[keep])
  _, inside = aria.interpolate_T_world_device(holey, traj.tracking_timestamp_us[[100, 520]] * 1000)
  np.testing.assert_array_equal(inside, [True, False])


def test_sample_hands_interpolates_between_valid_samples_only():
  t_us = np.array([0, 33_333, 66_667, 100_000])
  conf = np.array([[0.9, 0.8], [0.7, -1], [0.9, 0.9], [0.6, 0.9]])
  pos = np.zeros((4, 2, 3))
  pos[:, 0, 0] = [0.0, 1.0, 2.0, 3.0]
  pos[:, 1, 0] = [5.0, 0.0, 7.0, 8.0]
  query_us = np.array([16_666, 40_000, 90_000, 110_000, 200_000, -10_000])
  s = aria.sample_hand_track(t_us, conf > 0, conf, {"p": pos}, query_us * 1000)
  # Left is valid everywhere: linear interpolation inside, nearest sample within 17 ms outside.
  np.testing.assert_array_equal(s.valid[:, 0], [True, True, True, True, False, True])
  np.testing.assert_allclose(s.values["p"][:4, 0, 0], [0.5, 1.2, 2.7, 3.0], atol=1e-3)
  np.testing.assert_allclose(s.confidence[0, 0], 0.7)
  # Right is missing at 33 ms: 16.7 ms snaps to the valid sample at 0 (within 17 ms), 40 ms has no
  # valid sample within 17 ms (66.7 ms is 26.7 ms away) and is invalid.
  np.testing.assert_array_equal(s.valid[:, 1], [True, False, True, True, False, True])
  assert s.values["p"][0, 1, 0] == 5.0 and s.values["p"][1, 1, 0] == 0.0
  assert s.confidence[1, 1] == -1


def test_sample_wrist_and_palm_and_landmarks_at_frames():
  poses, results = hand_tracks()
  frames_ns = poses.tracking_timestamp_us * 1000 + 10_000_000  # 10 ms after each hand sample
  s = aria.sample_wrist_and_palm(poses, frames_ns)
  assert s.values["wrist_device"].shape == (len(frames_ns), 2, 3)
  np.testing.assert_allclose(np.linalg.norm(s.values["palm_normal_device"][s.valid], axis=-1), 1)
  both = poses.valid[:-1] & poses.valid[1:]
  np.testing.assert_array_equal(s.valid[:-1][both], True)
  a = 10_000 / np.diff(poses.tracking_timestamp_us)[:, None, None]
  expected = (1 - a) * poses.wrist_device[:-1] + a * poses.wrist_device[1:]
  np.testing.assert_allclose(s.values["wrist_device"][:-1][both], expected[both], atol=1e-12)
  lm = aria.sample_hand_landmarks(results, frames_ns)
  assert lm.values["landmarks_device"].shape == (len(frames_ns), 2, 21, 3)
  np.testing.assert_array_equal(lm.valid, s.valid)


@pytest.mark.parametrize("n", [1, 2])
def test_short_tracks(n):
  t_us = np.arange(n) * 33_333
  conf = np.ones((n, 2))
  s = aria.sample_hand_track(t_us, conf > 0, conf, {"p": np.ones((n, 2, 3))}, np.array([0, 10_000_000]))
  assert s.valid[0].all() and s.valid[1].all()
