"""Laundry: the articulated shirt's physics, the stages detected from panel poses, placement and
colors, and the scripted bimanual teleoperator.

One physics program is compiled for the module (a vmapped 50-step rollout) and shared by the
physics tests; stage detection runs on kinematics only.
"""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from egomimic_jax.sim import garment, laundry_env, laundry_expert, laundry_task

STEPS = 30  # 0.6 s at 50 Hz: past the stage latch (10 steps) and any settling
FOLDED = 3.05  # rad, a flap lying folded over (the knob resting on the table stops it short of pi)


@pytest.fixture(scope="module")
def env():
  return laundry_env.make()


def _with_folds(env, state, angles):
  """state with the four flaps (garment.FLAPS order) set to `angles` (rad) in qpos."""
  qpos = state.data.qpos.at[env.flap_qadr].set(jnp.asarray(angles, jnp.float32))
  return state.replace(data=state.data.replace(qpos=qpos))


@pytest.fixture(scope="module")
def rollout(env):
  """jit(vmap): states -> states after STEPS control steps holding the arms at home."""

  def run(s):
    def body(s, _):
      return env.step(s, env.home_q14), None
    return jax.lax.scan(body, s, None, length=STEPS)[0]

  return jax.jit(jax.vmap(run))


@pytest.fixture(scope="module")
def conditions(env):
  """jit: (state, flap angles (4,)) -> the stage conditions (3,) of that hand-set pose."""

  def f(state, angles):
    d = mjx.kinematics(env.model, _with_folds(env, state, angles).data)
    return laundry_task.stage_conditions(env.cfg.task, d.geom_xpos[env.panel_geom],
                                         d.geom_xmat[env.panel_geom])

  return jax.jit(f)


@pytest.fixture(scope="module")
def reset(env):
  """jit: (key, layout (3,)) -> state; NaN layout entries are sampled."""
  return jax.jit(env.reset)


NO_LAYOUT = jnp.asarray(np.full((3,), np.nan, np.float32))


@pytest.fixture(scope="module")
def state0(reset):
  return reset(jax.random.key(0), NO_LAYOUT)


def test_stages_from_hand_set_poses(env, state0, conditions):
  r, l, b = FOLDED, FOLDED, FOLDED
  cases = {
      (0, 0, 0, 0): (False, False, False),
      (r, 0, 0, 0): (True, False, False),
      (0, l, 0, 0): (False, True, False),
      (r, l, 0, 0): (True, True, False),
      (r, l, b, 0): (True, True, False),  # half the lower body is not "in half"
      (r, l, b, b): (True, True, True),
      (0, 0, b, b): (False, False, False),  # the sleeves must be folded inside
      (1.5, 0, 0, 0): (False, False, False),  # held up, not lying folded
      (2.2, 0, 0, 0): (False, False, False),
  }
  for angles, want in cases.items():
    got = tuple(bool(v) for v in np.asarray(conditions(state0, jnp.asarray(angles))))
    assert got == want, f"fold angles {angles}: stage conditions {got}, expected {want}"


def test_stage_order_and_latch():
  cfg = laundry_task.LaundryTaskConfig()
  upd = jax.jit(lambda s, c, t: laundry_task.update_from_conditions(cfg, s, c, t))

  def run(s, cond, n, t0=0):
    for t in range(n):
      s = upd(s, jnp.asarray(cond), jnp.int32(t0 + t))
    return s

  s = laundry_task.LaundryTaskState.initial()
  s = run(s, [False, True, False], 30)  # left sleeve first: nothing
  assert int(s.points) == 0
  s = run(s, [True, False, False], cfg.rest_steps - 1)  # not yet held long enough
  assert int(s.points) == 0
  s = run(s, [True, False, False], 1)
  assert int(s.points) == 1 and not bool(s.success)
  s = run(s, [False, False, False], 30)  # scored stages stay scored
  assert int(s.points) == 1
  s = run(s, [True, True, True], 30, t0=100)
  assert int(s.points) == 3 and bool(s.success)
  t = np.asarray(s.stage_t)
  assert t[0] < t[1] < t[2]


def test_rest_stays_flat_in_area_and_folds_stay(env, reset, rollout):
  keys = jax.random.split(jax.random.key(1), 3)
  states = jax.tree.map(lambda *v: jnp.stack(v), *[reset(k, NO_LAYOUT) for k in keys])
  # The third episode starts with every flap folded over (stage 3's end state).
  folded = jax.vmap(lambda s, f: _with_folds(env, s, f))(
      states, jnp.array([[0.0] * 4, [0.0] * 4, [FOLDED] * 4]))
  out = rollout(folded)
  obs = jax.vmap(env.observe)(out)
  assert not np.any(np.asarray(out.blowup))
  assert np.all(np.isfinite(np.asarray(out.data.qpos)))
  angles = np.asarray(obs["fold_angles"])
  np.testing.assert_allclose(angles[:2], 0.0, atol=0.05)
  assert np.all(angles[2] > 2.9), angles[2]
  # Flat shirts still lie where they were put, in the area; the folded one scored every stage
  # (detected inside `step`, in order).
  pose0 = np.asarray(states.data.qpos[:, env.shirt_qadr:env.shirt_qadr + 7])
  pose = np.asarray(obs["shirt_pose"])
  np.testing.assert_allclose(pose[:, :2], pose0[:, :2], atol=0.005)
  assert np.all(np.abs(pose[:, 2]) < 0.004)
  knobs = np.asarray(obs["knob_pos"])[:2]
  lo = np.array([env.cfg.area_x[0], env.cfg.area_y[0]]) - 0.003
  hi = np.array([env.cfg.area_x[1], env.cfg.area_y[1]]) + 0.003
  assert np.all((knobs[..., :2] >= lo) & (knobs[..., :2] <= hi))
  np.testing.assert_array_equal(np.asarray(out.task.points), [0, 0, 3])


def test_layout_and_area(env, reset):
  layout = jnp.asarray(np.array([0.40, 0.05, 0.3], np.float32))
  s = reset(jax.random.key(2), layout)
  pose = np.asarray(env.observe(s)["shirt_pose"])
  np.testing.assert_allclose(pose[:2], [0.40, 0.05], atol=1e-6)
  np.testing.assert_allclose(2 * math.atan2(pose[6], pose[3]), 0.3, atol=1e-5)
  np.testing.assert_allclose(np.asarray(s.layout), layout, atol=1e-6)
  # NaN entries are drawn: the yaw given, the position sampled (and then in the area).
  part = reset(jax.random.key(3), jnp.asarray(np.array([np.nan, np.nan, -0.2], np.float32)))
  assert abs(float(part.layout[2]) + 0.2) < 1e-6
  # Sampled layouts: yaw within +-30 degrees, every corner of the footprint in the area.
  lay = np.asarray(jax.vmap(env.sample_layout)(jax.random.split(jax.random.key(4), 512)))
  assert np.all(np.abs(lay[:, 2]) <= env.cfg.max_yaw + 1e-6)
  assert lay[:, 2].min() < -0.4 and lay[:, 2].max() > 0.4
  c, s_ = np.cos(lay[:, 2]), np.sin(lay[:, 2])
  fp = np.asarray(env.footprint)
  wx = lay[:, None, 0] + c[:, None] * fp[None, :, 0] - s_[:, None] * fp[None, :, 1]
  wy = lay[:, None, 1] + s_[:, None] * fp[None, :, 0] + c[:, None] * fp[None, :, 1]
  eps = 1e-5
  assert np.all((wx >= env.cfg.area_x[0] - eps) & (wx <= env.cfg.area_x[1] + eps))
  assert np.all((wy >= env.cfg.area_y[0] - eps) & (wy <= env.cfg.area_y[1] + eps))


def test_colors_train_and_heldout_disjoint(env):
  held = laundry_env.make(laundry_env.LaundryEnvConfig(shirt_colors="heldout"))
  keys = jax.random.split(jax.random.key(5), 256)
  idx_t, rgb_t = jax.vmap(env.shirt_color)(keys)
  idx_h, rgb_h = jax.vmap(held.shirt_color)(keys)
  # Every palette color is used, and no jittered train color comes near any held-out one.
  assert set(np.asarray(idx_t).tolist()) == set(range(len(laundry_env.SHIRT_PALETTES["train"])))
  assert set(np.asarray(idx_h).tolist()) == set(range(len(laundry_env.SHIRT_PALETTES["heldout"])))
  gap = np.abs(np.asarray(rgb_t)[:, None] - np.asarray(rgb_h)[None]).max(-1)
  assert gap.min() > 0.1
  with pytest.raises(ValueError, match="shirt_colors"):
    laundry_env.LaundryEnv(laundry_env.LaundryEnvConfig(shirt_colors="blue"))


def test_garment_model_is_built_as_documented():
  m = laundry_env.laundry_model()
  sh = garment.SHIRT
  assert m.npair == 4 * len(garment.KNOBS)  # every pad of both arms with every knob
  assert set(m.pair_dim.tolist()) == {3}
  # Flaps: hinges with a spring weaker than each flap's weight moment at rest (so folds stay).
  for flap in garment.FLAPS:
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"shirt_{flap}")
    b = m.jnt_bodyid[j]
    weight_moment = m.body_subtreemass[b] * 9.81 * np.linalg.norm(m.body_ipos[b][:2])
    assert 0 < m.jnt_stiffness[j] * math.pi < weight_moment, flap
    assert m.dof_damping[m.jnt_dofadr[j]] > 0
  assert sh.extent[1][1] - sh.extent[1][0] < 0.45


@pytest.mark.slow
def test_expert_folds_the_shirt(env):
  """One full expert episode (seed 5 of the n=40 quality run, which folded on every first try):
  all three stages, in order, no blow-up."""
  ex = laundry_expert.LaundryExpert(env)

  @jax.jit
  def run(k):
    s, x = laundry_expert.episode(env, ex, k, env.cfg.episode_steps)
    return s.task.points, s.task.stage_t, s.blowup

  points, stage_t, blowup = run(jax.random.split(jax.random.key(0), 40)[5])
  assert not bool(blowup)
  assert int(points) == 3
  assert np.all(np.diff(np.asarray(stage_t)) > 0)


@pytest.mark.slow
def test_grasp_plan_reaches_a_cuff_near_the_robot(env):
  """A shirt near the robot's edge of the area (center (0.343, -0.087) m, as episode 4 of the
  n=40 quality run): the right cuff lies where no approach leaning toward the fold line reaches.
  The plan finds a candidate that reaches it and the fold's arc, and the arc's middle (between
  its check points) is within the tracking tolerance."""
  from egomimic_jax import geometry
  from egomimic_jax.robots import ik as ik_lib

  ex = laundry_expert.LaundryExpert(env)
  s = env.reset(jax.random.key(0), jnp.array([0.343, -0.087, 0.015]))
  arm, flap = 1, 0  # the right arm folds the right sleeve (scene.ARMS order: left, right)
  T_base = ex._T_base(s)[arm]
  plan = jax.jit(ex._grasp_plan)(s, jnp.int32(flap), ex._q(s)[arm], T_base, jax.random.key(1))
  assert bool(plan["ok"]), float(plan["err"])
  # Track the arc as act does, at fractions between the plan's own checks.
  c, r0 = plan["c"], plan["r0"]
  q = plan["q_grasp"]
  for frac in np.linspace(0.05, 1.0, 20):
    # The TCP moves by the knob's displacement along its arc (act's fold target).
    arc = laundry_expert._arc_point(c, plan["axis"], r0, frac * plan["end"])
    p = plan["p_grasp"] + arc - (c + r0)
    R = geometry.axis_angle_to_mat(plan["axis"], frac * plan["dtilt"]) @ plan["R"]
    r = ik_lib.ik(p, R, q, T_base, iters=ex.cfg.track_iters, wrap=False)
    assert float(r.pos_err) < ex.cfg.track_tol, (frac, float(r.pos_err))
    q = r.q


def test_evaluation_grid_inside_the_placement_area(env):
  from egomimic_jax.eval import conditions
  c = conditions.make_laundry(16)
  assert len(set(c.labels)) == 8 and c.layouts.shape == (16, 3)
  for x, y, yaw in conditions.LAUNDRY_LAYOUTS:
    lo, hi = (np.asarray(v) for v in env.center_range(jnp.float32(yaw)))
    assert np.all(np.array([x, y]) >= lo) and np.all(np.array([x, y]) <= hi), (x, y, yaw)
  r = conditions.make_laundry(4, layout="random")
  assert np.all(np.isnan(r.layouts))
