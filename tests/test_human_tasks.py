"""The simulated human on Laundry and Groceries: the scenes, the grasp geometry, the shared hand
segments, task progress in short MJX episodes (slow) and an Aria recording of a new task (slow).

The fast tests build models and check geometry on MuJoCo's C kinematics; only the slow ones
compile MJX physics of these scenes.
"""

import json

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from flax import struct

from egomimic_jax.sim import (garment, groceries_env, human_groceries_env, human_groceries_expert,
                              human_laundry_env, human_laundry_expert, human_motion, human_scene,
                              laundry_task)


@pytest.fixture(scope="module")
def laundry():
  env = human_laundry_env.make()
  return env, human_laundry_expert.HumanLaundryExpert(env)


@pytest.fixture(scope="module")
def groceries():
  env = human_groceries_env.make()
  return env, human_groceries_expert.HumanGroceriesExpert(env)


@struct.dataclass
class _Kinematics:
  """The fields of MJX Data the experts read, filled from MuJoCo's C kinematics."""
  xpos: jax.Array
  xmat: jax.Array
  geom_xpos: jax.Array
  geom_xmat: jax.Array
  qpos: jax.Array


def _kinematics(m, qpos):
  d = mujoco.MjData(m)
  d.qpos[:] = qpos
  mujoco.mj_kinematics(m, d)
  f = lambda v, *shape: jnp.asarray(v, jnp.float32).reshape(-1, *shape) if shape else \
      jnp.asarray(v, jnp.float32)
  return _Kinematics(xpos=f(d.xpos), xmat=f(d.xmat, 3, 3), geom_xpos=f(d.geom_xpos),
                     geom_xmat=f(d.geom_xmat, 3, 3), qpos=f(d.qpos))


def _body_names(m):
  return {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(m.nbody)}


def test_human_scenes_have_the_tasks_objects_and_two_hands_no_arms(laundry, groceries):
  for env in (laundry[0], groceries[0]):
    m = env.mj_model
    names = _body_names(m)
    assert {"left/hand", "right/hand", "left/forearm", "right/forearm"} <= names
    assert not any(n.endswith("base_link") or n.endswith("/mount") for n in names if n)
    assert m.nmocap == 4 and m.neq == 2 and m.nu == 4
    assert env.landmark_site.shape == (2, 21)
    assert env.substeps == 2 and env.cfg.control_hz == 120.0
  assert {f"shirt_{p}" for p in garment.PANELS} <= _body_names(laundry[0].mj_model)
  assert {"bag", "bag_flap", "pack0", "pack1", "pack2"} <= _body_names(groceries[0].mj_model)


def test_pads_pinch_knobs_through_pairs_without_torsional_friction(laundry):
  m = laundry[0].mj_model
  gname = lambda g: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
  pairs = {(gname(a), gname(b)) for a, b in zip(m.pair_geom1, m.pair_geom2)}
  assert pairs == {(p, k) for p in human_scene.PADS for k in garment.KNOBS}
  assert np.all(m.pair_dim == 3)


def test_task_rest_times_are_the_robots_in_seconds(laundry, groceries):
  assert laundry[0].cfg.task.rest_steps == 24  # 0.2 s at 120 Hz, the robot's 10 at 50 Hz
  t = groceries[0].cfg.task
  assert (t.rest_steps, t.open_steps) == (24, 12)


def test_person_objects_shifted_left_of_the_robots(laundry, groceries):
  np.testing.assert_allclose(np.asarray(groceries[0].bag_positions),
                             groceries_env.BAG_POSITIONS + [0.0, -0.05], atol=1e-6)
  assert laundry[0].cfg.area_y == (-0.35, 0.25)


def test_knob_grasp_closes_along_the_fold_line_and_clears_the_table(laundry):
  env, ex = laundry
  m = env.mj_model
  qpos = np.array(m.qpos0)
  yaw = 0.3
  qpos[env.shirt_qadr:env.shirt_qadr + 7] = [0.4, -0.05, 0.0, np.cos(yaw / 2), 0, 0,
                                             np.sin(yaw / 2)]
  kin = _kinematics(m, qpos)

  class _State:
    data = kin

  for flap in range(4):
    p, R = ex._grasp(_State, jnp.int32(flap), jax.random.key(flap))
    p, R = np.asarray(p), np.asarray(R)
    _, axis = ex._hinge(_State, jnp.int32(flap))
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-5)
    assert abs(abs(np.dot(R[:, 1], np.asarray(axis))) - 1) < 1e-5  # pads close along the hinge
    assert R[2, 0] < -0.9  # fingers down
    # The pads' lowest corner (box half sizes along x and z) stays above the table.
    corners = np.array([[sx * 0.013, 0, sz * 0.011] for sx in (-1, 1) for sz in (-1, 1)])
    assert (p + corners @ R.T)[:, 2].min() > 0.0015
    # The knob lies between the pads' faces (within the pad's extent along the fingers).
    knob = np.asarray(kin.geom_xpos[env.knob_geom[flap]])
    local = R.T @ (knob - p)
    assert abs(local[0]) < 0.013 and abs(local[1]) < 0.005 and abs(local[2]) < 0.011


def test_hand_segments_reach_waypoints_and_arcs_turn_about_the_hinge():
  eye = jnp.tile(jnp.eye(3), (2, 1, 1))
  h = human_motion.Hands.at_rest(jnp.zeros((2, 3)), eye, jnp.full((2,), 0.04), 0, [0, 0])
  p1 = jnp.array([[0.1, 0.0, 0.0], [0.0, 0.2, 0.0]])
  axis = jnp.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
  r0 = jnp.array([[0.0, 0.0, 0.0], [0.0, 0.1, 0.0]])
  line_p1 = jnp.where(r0.any(1, keepdims=True), 0.0, p1)  # an arc keeps p1 = p0
  h = h.begin(jnp.array([True, True]), 0, jnp.array([1, 1]), line_p1, eye,
              jnp.array([0.006, 0.006]), jnp.array([10, 20]), arc_axis=axis, arc_r0=r0,
              arc_ang=jnp.array([0.0, jnp.pi / 2]))
  _, p, _, f = h.command(9)
  np.testing.assert_allclose(np.asarray(p[0]), [0.1, 0.0, 0.0], atol=1e-6)  # left: line, done
  np.testing.assert_allclose(np.asarray(f[0]), 0.006, atol=1e-6)
  _, p, _, _ = h.command(19)
  # Right: the point 0.1 m from the hinge line turned by 90 degrees about x: (0, -0.1, 0.1).
  np.testing.assert_allclose(np.asarray(p[1]), [0.0, -0.1, 0.1], atol=1e-6)
  # Only the chosen hands start a new segment.
  h2 = h.begin(jnp.array([False, True]), 20, jnp.array([5, 5]), p1, eye, jnp.zeros(2),
               jnp.array([3, 3]))
  assert np.asarray(h2.phase).tolist() == [1, 5] and int(h2.t0[0]) == 0


def test_recorder_builds_each_tasks_person():
  from experiments import human_recorder
  from experiments.configs import bowl, groceries, laundry
  for mod, env_type in ((laundry, human_laundry_env.HumanLaundryEnv),
                        (groceries, human_groceries_env.HumanGroceriesEnv)):
    cfg = mod.get_config()
    env, expert = human_recorder.human_world(cfg)
    assert isinstance(env, env_type) and expert.env is env
    assert env.cfg.episode_s == cfg.collect.hand.episode_s
  cfg = bowl.get_config()
  cfg.task = "kitchen"
  with pytest.raises(ValueError, match="kitchen"):
    human_recorder.human_world(cfg)


def test_recording_blocks_divide_each_tasks_episode():
  from experiments import human_recorder
  from experiments.configs import bowl, groceries, laundry
  for mod, want in ((bowl, 600), (laundry, 300), (groceries, 600)):
    h = mod.get_config().collect.hand
    n = human_recorder.chunk_steps(h.chunk_s, h.episode_s, 120.0)
    assert n == want and round(h.episode_s * 120) % n == 0 and n % human_recorder.FRAME_EVERY == 0
  with pytest.raises(ValueError, match="chunk_s"):
    human_recorder.chunk_steps(0.01, 1.0, 120.0)


# ---- MJX (slow) ------------------------------------------------------------------------------
@pytest.mark.slow
def test_human_folds_the_right_sleeve_in_two_seconds(laundry):
  """The robot's teleoperator folds it in 4.6 s (median); the person in about 1.5 s."""
  env, ex = laundry
  f = jax.jit(jax.vmap(lambda k: human_laundry_expert.episode(env, ex, k, 240)))
  s, x = f(jax.random.split(jax.random.key(3), 2))
  assert not np.any(np.asarray(s.blowup))
  assert np.all(np.asarray(s.task.points) >= 1), np.asarray(s.task.points)
  assert np.all(np.asarray(s.task.stage_t[:, 0]) < 240)


@pytest.mark.slow
def test_human_opens_the_bag_and_packs_the_first_pack(groceries):
  env, ex = groceries
  f = jax.jit(jax.vmap(lambda k: human_groceries_expert.episode(env, ex, k, 360)))
  s, x = f(jax.random.split(jax.random.key(4), 2))
  assert not np.any(np.asarray(s.blowup))
  assert np.all(np.asarray(s.task.opened))
  assert np.all(np.asarray(s.task.points) >= 2), np.asarray(s.task.points)


@pytest.mark.slow
@pytest.mark.parametrize("task", ["laundry", "groceries"])
def test_task_hand_recording_reads_back_with_the_aria_reader(task, tmp_path):
  from data_pipelines.aria import load_mps_recording
  from experiments import human_recorder
  from experiments.configs import groceries as groceries_config
  from experiments.configs import laundry as laundry_config
  cfg = {"laundry": laundry_config, "groceries": groceries_config}[task].get_config("smoke")
  cfg.collect.hand.update(batch=1, episode_s=1.0, chunk_s=0.5, rgb_size=40, dropout_rate=0.0,
                          tracking_noise=0.0)
  c = human_recorder.HumanCollector(cfg)
  tracks = []
  points = c.collect([0], tmp_path, seed=0, tracks_out=tracks)
  assert human_recorder.is_complete(tmp_path, 0)
  rec = load_mps_recording(tmp_path / "mps_episode_000000_vrs")
  assert len(rec.trajectory.tracking_timestamp_us) == 120
  assert len(rec.hand_tracking.tracking_timestamp_us) == 30 and len(rec.rgb) == 30
  assert rec.rgb.frame(0).shape == (40, 40, 3)
  # Without noise, the files' landmarks are the simulated hands' sites (world through SLAM).
  idx = np.searchsorted(rec.trajectory.tracking_timestamp_us,
                        rec.hand_tracking.tracking_timestamp_us)
  T_wd = rec.trajectory.T_world_device[idx]
  valid = rec.hand_tracking.confidence > 0
  assert valid.mean() > 0.5
  lm = np.einsum("fij,fhlj->fhli", T_wd[:, :3, :3], rec.hand_tracking.landmarks_device) \
      + T_wd[:, None, None, :3, 3]
  assert np.max(np.linalg.norm(lm - tracks[0]["landmarks"], axis=-1)[valid]) < 2e-3
  meta = json.loads((tmp_path / "episode_000000_episode.json").read_text())
  assert meta["task"] == task and meta["embodiment"] == "hand" and meta["points"] == points[0]
  if task == "laundry":
    assert len(meta["stage_steps"]) == laundry_task.NUM_STAGES
  else:
    assert len(meta["packed"]) == 3 and isinstance(meta["opened"], bool)
  assert meta["collection_time_s"] == pytest.approx(1.0 + cfg.collect.hand.reset_overhead_s)
