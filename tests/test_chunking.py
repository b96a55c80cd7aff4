"""Action chunks: spacing, padding past the end, frame of the current step, resampling."""

import numpy as np

from egomimic_jax.data import chunking, robot_pose, schema


def test_robot_chunks_take_every_second_step():
  values = np.arange(300, dtype=np.float32)[:, None]  # value = step index
  chunks, valid = chunking.gather_chunks(values)
  assert chunks.shape == (300, schema.CHUNK, 1) and valid.shape == (300, schema.CHUNK)
  np.testing.assert_array_equal(chunks[0, :, 0], 2 * np.arange(100))  # 4 s at 25 Hz
  np.testing.assert_array_equal(chunks[7, :5, 0], [7, 9, 11, 13, 15])
  assert valid[:101].all()


def test_past_the_end_repeats_the_last_value_and_is_masked():
  chunks, valid = chunking.gather_chunks(np.arange(30.0)[:, None])
  np.testing.assert_array_equal(valid[0], np.arange(100) < 15)
  np.testing.assert_array_equal(valid[29], np.arange(100) < 1)
  np.testing.assert_array_equal(chunks[0, 15:, 0], 29.0)
  np.testing.assert_array_equal(chunks[28, :, 0], [28] + [29] * 99)


def rigid(yaw, t):
  c, s = np.cos(yaw), np.sin(yaw)
  T = np.eye(4)
  T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
  T[:3, 3] = t
  return T


def test_a_point_fixed_in_the_world_moves_against_the_camera():
  n = 10
  p_world = np.array([1.0, 2.0, 3.0])
  # The camera slides +x by 0.1 m per step: T_cam_world translates by -x.
  T_cam_world = np.stack([rigid(0.0, [-0.1 * t, 0, 0]) for t in range(n)])
  chunks = np.broadcast_to(p_world, (n, 100, 1, 3))
  out = chunking.to_current_frame(chunks, T_cam_world)
  assert out.shape == (n, 100, 1, 3)
  # Within one chunk the frame is step t's: the point stays put; across steps it recedes in -x.
  np.testing.assert_allclose(out[:, 0, 0], p_world - np.outer(0.1 * np.arange(n), [1, 0, 0]))
  np.testing.assert_allclose(out, np.broadcast_to(out[:, :1], out.shape))
  # A camera yawed by 90 degrees sees world +x along its -y.
  out = chunking.to_current_frame(np.array([[[1.0, 0, 0]]]), rigid(-np.pi / 2, [0, 0, 0]))
  np.testing.assert_allclose(out[0, 0], [0, -1, 0], atol=1e-12)


def test_future_points_are_expressed_in_the_current_frame():
  # A point moving +x in the world, seen by a camera moving +x at the same speed: at step t the
  # chunk shows the point's future displacement relative to where the camera is *now*.
  n = 8
  track = np.stack([[0.5 * t, 0.0, 1.0] for t in range(n)])
  chunks, _ = chunking.gather_chunks(track, chunk=3, stride=1)
  T_cam_world = np.stack([rigid(0.0, [-0.5 * t, 0, 0]) for t in range(n)])
  out = chunking.to_current_frame(chunks, T_cam_world)
  np.testing.assert_allclose(out[2], [[0, 0, 1], [0.5, 0, 1], [1.0, 0, 1]])


def test_robot_action_chunks_are_fk_of_the_commands():
  n = 40
  rng = np.random.default_rng(1)
  action = rng.uniform(-1, 1, (n, 14)).astype(np.float32)
  T_camera_base = np.stack([rigid(0.3, [-0.2, 0.1, 0.8]), rigid(-0.3, [0.2, 0.1, 0.8])])
  c = chunking.robot_action_chunks(action, T_camera_base)
  assert c.pose.shape == (n, 100, schema.POSE_DIM) and c.joints.shape == (n, 100, schema.JOINT_DIM)
  assert c.pose_mask.shape == (n, 100, 2) and c.joint_mask.shape == (n, 100)
  assert c.pose.dtype == c.joints.dtype == np.float32
  tcp = robot_pose.tcp_in_camera(action, T_camera_base).reshape(n, 6)
  np.testing.assert_allclose(c.pose[3, :5], tcp[3:13:2], atol=1e-6)
  np.testing.assert_array_equal(c.joints[3, :5], action[3:13:2])
  np.testing.assert_array_equal(c.pose_mask[..., 0], c.joint_mask)
  np.testing.assert_array_equal(c.joint_mask[3], np.arange(100) < 19)
  # A camera that moved against the rig shifts every chunk by its own step's motion.
  T_cam_rig = np.stack([rigid(0.0, [0.01 * t, 0, 0]) for t in range(n)])
  moved = chunking.robot_action_chunks(action, T_camera_base, T_cam_rig=T_cam_rig)
  np.testing.assert_allclose(moved.pose[5] - c.pose[5], np.tile([0.05, 0, 0], (100, 2)), atol=1e-6)


def test_resampling_a_linear_track_is_exact():
  rng = np.random.default_rng(2)
  t_ns = np.cumsum(rng.integers(20_000_000, 45_000_000, 200)).astype(np.int64)  # irregular ~30 Hz
  a, b = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.1, -0.7])  # per second
  track = a + b * (t_ns[:, None] / 1e9)
  query = t_ns[:50] + 7_000_000
  chunks, valid = chunking.resample_chunks(t_ns, track, query, horizon_s=chunking.HAND_HORIZON_S)
  assert chunks.shape == (50, 100, 3) and valid.shape == (50, 100) and valid.all()
  q = query[:, None] + np.arange(100) * 10_000_000  # 1 s over 100 steps
  np.testing.assert_allclose(chunks, a + b * (q[..., None] / 1e9), atol=1e-12)


def test_resampling_validity_end_and_invalid_samples():
  t_ns = np.arange(0, 2_000_000_000, 100_000_000)  # 10 Hz for 1.9 s
  values = np.arange(20.0)[:, None, None] * np.ones((1, 2, 3))  # two hands
  valid = np.ones((20, 2), bool)
  valid[5, 1] = False  # the right hand drops out at 0.5 s
  chunks, ok = chunking.resample_chunks(t_ns, values, [0, 1_500_000_000], 1.0, chunk=10,
                                        valid=valid)
  assert chunks.shape == (2, 10, 2, 3) and ok.shape == (2, 10, 2)
  np.testing.assert_array_equal(ok[0, :, 0], True)
  np.testing.assert_array_equal(ok[0, :, 1], np.arange(10) != 5)  # exactly at the bad sample
  np.testing.assert_array_equal(ok[1, :, 0], np.arange(10) < 5)  # 1.5 s + 0.4 s = the last sample
  np.testing.assert_array_equal(chunks[1, 5:, 0, 0], 19.0)  # clamped to the last sample
  # Between samples a step needs both neighbours.
  _, ok = chunking.resample_chunks(t_ns, values, [450_000_000], 0.2, chunk=2, valid=valid)
  np.testing.assert_array_equal(ok[0, :, 1], [False, False])
  _, ok = chunking.resample_chunks(t_ns, values, [-1], 0.2, chunk=2)
  np.testing.assert_array_equal(ok[0], [False, True])  # before the first sample


def test_resampling_max_gap():
  t_ns = np.array([0, 100, 1000, 1100])
  _, ok = chunking.resample_chunks(t_ns, np.zeros((4, 1)), [0], 1.1e-6, chunk=11, max_gap_ns=200)
  np.testing.assert_array_equal(ok[0], [True, True] + [False] * 8 + [True])


def test_resampling_the_robot_track_matches_fixed_rate_chunks():
  t_ns = np.arange(120, dtype=np.int64) * 20_000_000
  values = np.random.default_rng(3).normal(size=(120, 14)).astype(np.float32)
  a, va = chunking.resample_chunks(t_ns, values, t_ns, chunking.ROBOT_HORIZON_S)
  b, vb = chunking.gather_chunks(values)
  np.testing.assert_array_equal(a, b)
  np.testing.assert_array_equal(va, vb)
