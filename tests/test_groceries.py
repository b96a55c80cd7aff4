"""Groceries: the bag's flap and handle, the points logic, bag placement, and resting physics.

One compiled program serves every physics test: ten episodes reset (one per bag position), some
set by hand (qpos of a pack, the flap, the left arm), all stepped for 0.4 s (20 control steps).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from egomimic_jax import geometry
from egomimic_jax.robots import ik as ik_lib
from egomimic_jax.sim import grocery_objects as go
from egomimic_jax.sim import groceries_env as genv
from egomimic_jax.sim import groceries_expert, groceries_task

STEPS = 20
N = len(genv.BAG_POSITIONS)
PACK_IN, FLAP_DROP, HELD, FLAP_RELEASED = 1, 2, 3, 4  # hand-set episodes; the others rest at home
HELD_ANGLE, RELEASE_ANGLE = 1.0, 1.0


@pytest.fixture(scope="module")
def env():
  return genv.make()


def _set(s, i, adr, values):
  """State batch with qpos[i, adr] = values and episode i's velocities zeroed."""
  return s.replace(data=s.data.replace(qpos=s.data.qpos.at[i, adr].set(values),
                                       qvel=s.data.qvel.at[i].set(0.0)))


def _handle_ik(env, s0, i, ang):
  """Left-arm joints (6,) holding the handle of episode i's flap lifted by `ang` (rad)."""
  R = groceries_expert.HANDLE_RS[0]
  hinge = s0.data.xpos[i, env.bag_body] + jnp.asarray(go.BAG.hinge)
  rot = geometry.axis_angle_to_mat(jnp.array([-1.0, 0.0, 0.0]), ang)
  bar = hinge + rot @ jnp.asarray(go.BAG.handle_in_flap)
  tcp = bar + groceries_expert.GroceriesExpertConfig().handle_depth * R[:, 0]
  b = env.base_body["left"]
  T_base = geometry.make_T(s0.data.xmat[i, b], s0.data.xpos[i, b])
  q_seed = env.home_q14[:6].at[5].add(-jnp.sign(env.home_q14[5]) * jnp.pi)
  return ik_lib.ik(tcp, R, q_seed, T_base, iters=60, wrap=False)


@pytest.fixture(scope="module")
def sim(env):
  """One compiled program: ten fresh episodes (the bag at positions 0..9), four of them set by hand,
  all stepped STEPS control steps. Episode PACK_IN: pack 0 inside the bag; FLAP_DROP: pack 1 just
  above the closed flap; HELD: flap lifted, the left arm set by IK onto the handle, fingers on the
  bar, the joints and a closed gripper commanded; FLAP_RELEASED: flap lifted, nothing holding it.
  Returns (initial states, final states, IK ok of the held handle)."""

  @jax.jit
  def run(keys):
    s0 = jax.vmap(env.reset)(keys, jnp.arange(N))
    s = s0
    bag = s0.data.xpos[:, env.bag_body]
    adr0 = np.arange(env.pack_qadr[0], env.pack_qadr[0] + 7)
    adr1 = np.arange(env.pack_qadr[1], env.pack_qadr[1] + 7)
    unit = jnp.array([1.0, 0.0, 0.0, 0.0])
    s = _set(s, PACK_IN, adr0, jnp.r_[bag[PACK_IN, :2] + jnp.array([0.01, -0.02]),
                                      go.PACK.rest_z + 0.002, unit])
    s = _set(s, FLAP_DROP, adr1, jnp.r_[bag[FLAP_DROP, :2] + jnp.array([0.0, -0.01]),
                                        go.BAG.height + go.BAG.flap + 0.03 + go.PACK.rest_z, unit])
    res = _handle_ik(env, s0, HELD, HELD_ANGLE)
    s = _set(s, HELD, np.array([env.flap_qadr]), HELD_ANGLE)
    s = _set(s, HELD, env.arm_qadr["left"], res.q)
    s = _set(s, HELD, env.finger_qadr["left"], 0.027)
    s = _set(s, FLAP_RELEASED, np.array([env.flap_qadr]), RELEASE_ANGLE)
    a = jnp.broadcast_to(env.home_q14, (N, 14))
    a = a.at[HELD, :6].set(res.q).at[HELD, 6].set(0.021)

    def body(s, _):
      return jax.vmap(env.step)(s, a), None

    s, _ = jax.lax.scan(body, s, None, length=STEPS)
    return s0, s, res.ok

  return run(jax.random.split(jax.random.key(0), N))


RESTING = np.array([i for i in range(N) if i not in (PACK_IN, FLAP_DROP, HELD, FLAP_RELEASED)])


# ---- points logic (pure) -------------------------------------------------------------------------
def _update(s, cfg, pack_pos, flap=0.0, held=False):
  bag = jnp.array([0.3, 0.0, 0.0])
  handle = jnp.array([0.3, 0.02, 0.24])
  return groceries_task.update(
      cfg, s, pack_pos=jnp.asarray(pack_pos, jnp.float32), pack_vel=jnp.zeros((go.N_PACKS, 3)),
      bag_pos=bag, flap_angle=jnp.float32(flap), handle_pos=handle,
      tcp_pos=handle + (jnp.array([0.0, 0.0, 0.005]) if held else jnp.array([0.0, 0.0, 0.1])),
      finger=jnp.float32(0.027 if held else 0.057))


def test_points_count_each_pack_once_and_only_inside():
  cfg = groceries_task.GroceriesTaskConfig()
  inside = [0.32, -0.02, 0.011]
  outside = [[0.30, -0.30, 0.011], [0.30, 0.10, 0.011], [0.30, 0.0, 0.125]]  # table, beside, on flap
  s = groceries_task.GroceriesTaskState.initial()
  for _ in range(cfg.rest_steps + 3):
    s = _update(s, cfg, outside)
  assert int(s.points) == 0 and not bool(s.success)
  for _ in range(cfg.rest_steps - 1):
    s = _update(s, cfg, [inside] + outside[1:])
  assert int(s.points) == 0  # not yet at rest long enough
  s = _update(s, cfg, [inside] + outside[1:])
  assert int(s.points) == 1 and s.packed.tolist() == [True, False, False]
  # Taken out and put back: still one point for that pack.
  for pos in (outside, [inside] + outside[1:]):
    for _ in range(cfg.rest_steps + 2):
      s = _update(s, cfg, pos)
  assert int(s.points) == 1
  for _ in range(cfg.rest_steps):
    s = _update(s, cfg, [inside, [0.28, 0.03, 0.033], [0.30, 0.0, 0.055]])
  assert int(s.points) == 3 and bool(s.success) and not bool(s.opened)


def test_open_bag_needs_a_closed_hand_at_the_lifted_handle():
  cfg = groceries_task.GroceriesTaskConfig()
  s = groceries_task.GroceriesTaskState.initial()
  for _ in range(cfg.open_steps + 2):
    s = _update(s, cfg, [[0.3, -0.3, 0.011]] * 3, flap=1.2, held=False)  # knocked up, no hand
  assert not bool(s.opened)
  for _ in range(cfg.open_steps + 2):
    s = _update(s, cfg, [[0.3, -0.3, 0.011]] * 3, flap=0.1, held=True)  # held, flap not lifted
  assert not bool(s.opened)
  for _ in range(cfg.open_steps):
    s = _update(s, cfg, [[0.3, -0.3, 0.011]] * 3, flap=1.0, held=True)
  assert bool(s.opened) and int(s.points) == 1


# ---- placement -----------------------------------------------------------------------------------
def test_layout_honored_for_all_ten_positions(env, sim):
  s0, _, _ = sim
  np.testing.assert_allclose(s0.bag_xy, genv.BAG_POSITIONS, atol=1e-6)
  np.testing.assert_allclose(s0.data.xpos[:, env.bag_body, :2], genv.BAG_POSITIONS, atol=1e-5)
  # The handle sits at the flap's free edge of each placed bag.
  hinge = np.asarray(genv.BAG_POSITIONS) + np.asarray(go.BAG.hinge)[:2]
  handle = hinge + np.asarray(go.BAG.handle_in_flap)[:2]
  np.testing.assert_allclose(s0.data.geom_xpos[:, env.handle_geom, :2], handle, atol=1e-5)
  # Packs in the right arm's area, apart from each other, and the area clear of every bag.
  packs = np.asarray(s0.data.xpos[:, env.pack_body, :2])
  cfg = env.cfg
  assert np.all((packs[..., 0] >= cfg.area_x[0]) & (packs[..., 0] <= cfg.area_x[1]))
  assert np.all((packs[..., 1] >= cfg.area_y[0]) & (packs[..., 1] <= cfg.area_y[1]))
  d = np.linalg.norm(packs[:, :, None] - packs[:, None], axis=-1) + np.eye(3)
  assert np.all(d > cfg.min_separation)
  pack_reach = np.hypot(go.PACK.half[0], go.PACK.half[1])  # any yaw
  assert cfg.area_y[1] + pack_reach < np.min(genv.BAG_POSITIONS[:, 1]) - go.BAG.outer_y


def test_layout_as_xy_and_nan(env):
  k = jax.random.key(2)
  np.testing.assert_allclose(env.bag_xy_of(k, jnp.array([0.31, 0.02])), [0.31, 0.02], atol=1e-6)
  np.testing.assert_allclose(env.bag_xy_of(k, jnp.int32(7)), genv.BAG_POSITIONS[7])
  drawn = np.asarray(env.bag_xy_of(k, jnp.array([np.nan, np.nan])))
  assert np.min(np.linalg.norm(genv.BAG_POSITIONS - drawn, axis=-1)) < 1e-6
  drawn = np.stack([np.asarray(env.bag_xy_of(kk)) for kk in jax.random.split(k, 30)])
  assert len({tuple(v) for v in drawn.round(4).tolist()}) >= 5  # drawn among the ten


# ---- physics -------------------------------------------------------------------------------------
def test_no_blowup_packs_rest_on_table_flap_closed(env, sim):
  s0, s, _ = sim
  assert not np.any(np.asarray(s.blowup))
  assert np.all(np.isfinite(np.asarray(s.data.qpos)))
  z = np.asarray(s.data.xpos[RESTING][:, env.pack_body, 2])
  np.testing.assert_allclose(z, go.PACK.rest_z, atol=2e-3)
  np.testing.assert_allclose(s.data.xpos[RESTING][:, env.pack_body, :2],
                             s0.data.xpos[RESTING][:, env.pack_body, :2], atol=3e-3)
  assert np.all(np.abs(np.asarray(s.data.qpos[RESTING, env.flap_qadr])) < 0.02)
  assert np.all(np.asarray(s.task.points[RESTING]) == 0)


def test_pack_placed_inside_scores(env, sim):
  _, s, _ = sim
  assert s.task.packed[PACK_IN].tolist() == [True, False, False]
  assert int(s.task.points[PACK_IN]) == 1 and not bool(s.task.success[PACK_IN])


def test_closed_flap_blocks_a_dropped_pack(env, sim):
  _, s, _ = sim
  z = float(s.data.xpos[FLAP_DROP, env.pack_body[1], 2])
  assert go.BAG.height < z < go.BAG.height + 0.03, z  # lying on the flap, above the opening
  assert abs(float(s.data.qpos[FLAP_DROP, env.flap_qadr])) < 0.02
  assert int(s.task.points[FLAP_DROP]) == 0


def test_released_flap_closes(env, sim):
  _, s, _ = sim
  assert abs(float(s.data.qpos[FLAP_RELEASED, env.flap_qadr])) < 0.05
  assert not bool(s.task.opened[FLAP_RELEASED])


def test_held_handle_keeps_the_flap_open_and_scores_open_bag(env, sim):
  _, s, ik_ok = sim
  assert bool(ik_ok)
  assert float(s.data.qpos[HELD, env.flap_qadr]) > 0.8
  assert bool(s.task.opened[HELD]) and int(s.task.points[HELD]) == 1


# ---- expert --------------------------------------------------------------------------------------
@pytest.mark.slow
def test_expert_opens_the_bag_and_packs(env):
  """Eleven seconds of one MJX episode: the bag is opened and at least one pack put in."""
  ex = groceries_expert.GroceriesExpert(env)

  @jax.jit
  def run(k):
    s, x = groceries_expert.episode(env, ex, k, 550, layout=jnp.int32(4))
    return s.task, s.blowup

  task, blowup = run(jax.random.key(3))
  assert not bool(blowup)
  assert bool(task.opened) and int(task.n_packed) >= 1
