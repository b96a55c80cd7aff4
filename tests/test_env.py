"""The MJX world: reset/step/observe under jit and vmap, randomization, blow-up handling."""

import chex
import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx
import numpy as np
import pytest

from egomimic_jax.sim import env as env_lib
from egomimic_jax.sim import objects, variants

B = 3


@pytest.fixture(scope="module")
def env():
  return env_lib.make()


@pytest.fixture(scope="module")
def fns(env):
  reset = jax.jit(jax.vmap(env.reset))

  @jax.jit
  @chex.assert_max_traces(n=1)
  def step(s, a):
    return jax.vmap(env.step)(s, a)

  return reset, step


@pytest.fixture(scope="module")
def rolled(env, fns):
  reset, step = fns
  s0 = reset(jax.random.split(jax.random.key(0), B))
  s = s0
  a = jnp.tile(env.home_q14, (B, 1))
  for _ in range(4):  # a second, third... call must not retrace
    s = step(s, a)
  return s0, s


def test_reset_randomizes_and_is_reproducible(env, fns, rolled):
  reset, _ = fns
  s0, _ = rolled
  again = reset(jax.random.split(jax.random.key(0), B))
  np.testing.assert_array_equal(np.asarray(s0.data.qpos), np.asarray(again.data.qpos))
  toy_xy = np.asarray(s0.data.qpos[:, env.toy_qadr:env.toy_qadr + 2])
  assert len({tuple(np.round(p, 4)) for p in toy_xy}) == B
  lo = np.array([env.cfg.area_x[0], env.cfg.area_y[0]])
  hi = np.array([env.cfg.area_x[1], env.cfg.area_y[1]])
  assert np.all(toy_xy >= lo) and np.all(toy_xy <= hi)
  # Mount perturbation stays within the configured bound.
  mounts = np.asarray(s0.fields["body_pos"])[:, env.mount_body["right"]]
  nominal = env.mj_model.body_pos[env.mount_body["right"]]
  assert np.all(np.abs(mounts - nominal) <= env.cfg.base_perturb + 1e-6)


def test_step_finite_shapes_and_resting_objects(env, rolled):
  _, s = rolled
  obs = jax.vmap(env.observe)(s)
  chex.assert_shape(obs["qpos"], (B, 14))
  chex.assert_shape(obs["qvel"], (B, 14))
  chex.assert_shape(obs["T_world_base"], (B, 2, 4, 4))
  for v in jax.tree.leaves(obs):
    assert np.all(np.isfinite(np.asarray(v)))
  assert not np.any(np.asarray(s.blowup))
  assert np.all(np.asarray(s.t) == 4)
  # Toy and bowl rest on the table where they were put.
  assert np.all(np.abs(np.asarray(obs["toy_pose"][:, 2]) - 0.025) < 0.02)
  assert np.all(np.abs(np.asarray(obs["bowl_pose"][:, 2])) < 0.005)


def test_toy_dropped_into_the_bowl_scores_one_point_through_step(env, fns, rolled):
  """The points logic as `step` runs it: environment 0's toy let go 3 cm above its bowl's bottom
  settles there and scores once; the other environments, toys on the table, score nothing."""
  _, step = fns
  _, s = rolled
  bowl_xy = s.data.qpos[0, env.bowl_qadr:env.bowl_qadr + 2]
  toy = s.data.qpos[0, env.toy_qadr:env.toy_qadr + 7]
  toy = toy.at[:2].set(bowl_xy).at[2].set(0.025 + 0.03)
  s = s.replace(data=s.data.replace(qpos=s.data.qpos.at[0, env.toy_qadr:env.toy_qadr + 7].set(toy),
                                    qvel=s.data.qvel.at[0].set(0.0)))
  a = jnp.tile(env.home_q14, (B, 1))
  for _ in range(env.cfg.task.rest_steps + 30):
    s = step(s, a)
  assert np.asarray(s.task.points).tolist() == [1, 0, 0]
  assert np.asarray(s.task.n_filled).tolist() == [1, 0, 0] and not np.any(np.asarray(s.blowup))


def test_action_to_ctrl_drives_both_fingers(env):
  a = jnp.arange(14.0)
  c = env.action_to_ctrl(a)
  assert c.shape == (16,)
  np.testing.assert_array_equal(np.asarray(c[6:8]), [6, 6])
  np.testing.assert_array_equal(np.asarray(c[14:16]), [13, 13])


def test_blowup_is_flagged_and_frozen(env, fns, rolled):
  _, step = fns
  _, s = rolled
  qvel = s.data.qvel.at[1, env.toy_vadr].set(jnp.nan)
  bad = s.replace(data=s.data.replace(qvel=qvel))
  out = step(bad, jnp.tile(env.home_q14, (B, 1)))
  blow = np.asarray(out.blowup)
  assert blow[1] and not blow[0] and not blow[2]
  assert np.all(np.isfinite(np.asarray(out.data.qpos)))
  for v in jax.tree.leaves(out.task):
    assert np.all(np.isfinite(np.asarray(v)))
  # Frozen: the blown-up environment keeps its state and its task state, and stays flagged; the
  # others step on.
  again = step(out, jnp.tile(env.home_q14, (B, 1)))
  for later in (out, again):
    np.testing.assert_array_equal(np.asarray(later.data.qpos[1]), np.asarray(bad.data.qpos[1]))
    for a, b in zip(jax.tree.leaves(later.task), jax.tree.leaves(bad.task)):
      np.testing.assert_array_equal(np.asarray(a)[1], np.asarray(b)[1])
  assert np.asarray(again.blowup).tolist() == [False, True, False]
  assert np.asarray(again.t).tolist() == (np.asarray(s.t) + 2).tolist()
  assert not np.array_equal(np.asarray(again.data.time[0]), np.asarray(s.data.time[0]))


@pytest.mark.slow
def test_substep_data_ends_where_step_does(env, fns, rolled):
  """The substeps a trace records are the ones `step` runs: same controls, same last state."""
  _, step = fns
  _, s = rolled
  a = jnp.tile(env.home_q14, (B, 1)).at[:, 0].add(0.3)  # the waist turns: the arm moves
  sub = jax.jit(jax.vmap(env.substep_data))(s, a)
  out = step(s, a)
  chex.assert_shape(sub.qpos, (B, env.substeps, env.mj_model.nq))
  np.testing.assert_array_equal(np.asarray(sub.ctrl[:, 0]), np.asarray(out.ctrl))
  np.testing.assert_allclose(np.asarray(sub.qpos[:, -1]), np.asarray(out.data.qpos), atol=1e-6)
  assert np.abs(np.asarray(sub.qpos[:, 0] - sub.qpos[:, -1])).max() > 1e-4  # the substeps differ


# Model fields in which MuJoCo's compiles of the object pairs differ but that the tables need not
# carry, since MJX's JAX implementation does not read them in these scenes: the bounding-volume
# hierarchy (MuJoCo C's mid-phase and ray casts), the camera and light offsets from the subtree
# centre of mass (read only for "trackcom" modes; every camera and light here is fixed), the dofs'
# length scales (C's sleep and sparse-Jacobian heuristics) and the geoms' same-frame flag (a
# shortcut of C's kinematics).
_UNREAD_BY_MJX = ("bvh_aabb", "bvh_nodeid", "cam_poscom0", "light_poscom0", "dof_length",
                  "geom_sameframe")


def _numeric_fields(m):
  return {f: v for f in dir(m) if not f.startswith("_")
          and isinstance(v := getattr(m, f), np.ndarray) and v.dtype.kind in "fiub"}


def test_variant_fields_match_a_compiled_model():
  """The (toy, bowl) model assembled from tables equals MuJoCo's compile of that pair in every
  numeric field MJX reads: the tables' fields where they have them, the shared model's elsewhere."""
  tables = variants.bowl_variant_tables()
  from egomimic_jax.sim import scene
  shared = _numeric_fields(scene.bowl_model(0, 0))
  for toy, bowl in [(1, 2), (4, 1), (2, 0)]:
    ref = _numeric_fields(scene.bowl_model(toy, bowl))
    got = variants.select(tables, jnp.int32(toy), jnp.int32(bowl))
    assert set(got) <= set(ref)
    for f, want in ref.items():
      if f in _UNREAD_BY_MJX:
        continue
      have = np.asarray(got[f]) if f in got else shared[f]
      assert have.shape == want.shape, f"field {f} of toy {toy} bowl {bowl}"
      np.testing.assert_allclose(have, want, rtol=1e-5, atol=1e-6,
                                 err_msg=f"field {f} of toy {toy} bowl {bowl}")


def _colliding_condims(m):
  return {m.geom(i).name: int(m.geom_condim[i]) for i in range(m.ngeom)
          if m.geom_contype[i] or m.geom_conaffinity[i]}


def test_bowl_scenes_have_sliding_friction_contacts_only():
  """Robot and human bowl scenes: every contact at condim 3 (4 pyramidal rows each), the toy's
  free joint damped, 4 pairs per collision function, the deepest contacts kept; the Groceries rigs keep the pads' torsional
  friction (condim 4), their own broad phase and their own cap per condim group."""
  from egomimic_jax.sim import groceries_env, human_groceries_env, human_scene, scene
  from egomimic_jax.sim import grocery_objects as go
  for name, m in (("robot", scene.bowl_model(2, 1)), ("human", human_scene.human_model(2, 1))):
    assert m.numeric("max_geom_pairs").data[0] == objects.BOWL_SCENE_MAX_GEOM_PAIRS, name
    assert m.numeric("max_contact_points").data[0] == objects.BOWL_SCENE_MAX_CONTACT_POINTS, name
    dims = _colliding_condims(m)
    assert set(dims.values()) == {objects.BOWL_SCENE_CONDIM}, (name, dims)
    assert any(k.endswith("_pad") for k in dims), name
    j = m.joint("toy")
    assert j.type == mujoco.mjtJoint.mjJNT_FREE
    np.testing.assert_allclose(m.dof_damping[j.dofadr[0]:j.dofadr[0] + 6], objects.TOY_ROLL_DAMPING)
    # A resting scene's contacts (MuJoCo C): the toy and the bowl on the table.
    d = mujoco.MjData(m)
    for _ in range(100):
      mujoco.mj_step(m, d)
    assert d.ncon > 0 and set(d.contact.dim[:d.ncon].tolist()) == {3}, name
    rows = d.efc_type[:d.nefc] == mujoco.mjtConstraint.mjCNSTR_CONTACT_PYRAMIDAL
    assert rows.sum() == 4 * d.ncon, name
    # MJX sizes its contact arrays by the cap (the narrow phase's candidates are more).
    assert mjx.make_data(m).contact.dist.shape[0] == objects.BOWL_SCENE_MAX_CONTACT_POINTS, name
  for name, m in (("groceries", groceries_env.groceries_model()),
                  ("human groceries", human_groceries_env.human_groceries_model())):
    pads = {k: v for k, v in _colliding_condims(m).items() if k.endswith("_pad")}
    assert pads and set(pads.values()) == {4}, (name, pads)
    assert m.numeric("max_geom_pairs").data[0] == 10, name
    assert m.numeric("max_contact_points").data[0] == go.GROCERIES_MAX_CONTACT_POINTS, name
    # Two condim groups, each capped: 32 of the 58 condim-3 slots and 32 of the 64 pads'.
    dims = np.asarray(mjx.make_data(m).contact.dim)
    assert {g: int(np.sum(dims == g)) for g in (3, 4)} == {3: 32, 4: 32}, name
