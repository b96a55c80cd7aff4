"""ViperX 300 S kinematics: constants against the MJCF, FK against MuJoCo, IK success and failure."""

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from egomimic_jax.robots import ik, viperx
from egomimic_jax.sim import scene

N_FK = 20  # random configurations per arm and model
N_IK = 100  # random reachable targets per arm

fk_jit = jax.jit(viperx.fk)
ik_jit = jax.jit(functools.partial(ik.ik, iters=40))
ik_multistart_jit = jax.jit(functools.partial(ik.ik_multistart, iters=40))


def _perturbed_model():
  """The bowl scene with each mount moved by a few mm and tilted by ~0.5 degree, as an episode's
  randomization would."""
  m = mujoco.MjModel.from_xml_string(scene.bowl_xml())
  rng = np.random.default_rng(3)
  for arm in scene.ARMS:
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{arm}/mount")
    m.body_pos[b] += rng.uniform(-0.005, 0.005, 3)
    dq = np.concatenate([[1.0], rng.normal(0, 0.005, 3)])
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, m.body_quat[b], dq / np.linalg.norm(dq))
    m.body_quat[b] = quat
  return m


@pytest.fixture(scope="module", params=["nominal", "perturbed_mount"])
def model(request):
  return scene.bowl_model() if request.param == "nominal" else _perturbed_model()


def _random_q(rng, n):
  return rng.uniform(viperx.JOINT_LOWER, viperx.JOINT_UPPER, (n, 6))


def _set_arm(m, d, arm, q):
  for name, v in zip(scene.arm_joint_names(arm), q):
    d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]] = v


def _mujoco_tcp(m, arm, qs):
  """MuJoCo's TCP site pose for each row of qs (n, 6): positions (n, 3), rotations (n, 3, 3)."""
  d = mujoco.MjData(m)
  site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{arm}/tcp")
  pos, rot = [], []
  for q in qs:
    _set_arm(m, d, arm, q)
    mujoco.mj_kinematics(m, d)
    pos.append(d.site_xpos[site].copy())
    rot.append(d.site_xmat[site].reshape(3, 3).copy())
  return np.array(pos), np.array(rot)


def _rot_angle(Ra, Rb):
  return np.arccos(np.clip((np.trace(np.swapaxes(Ra, -1, -2) @ Rb, axis1=-2, axis2=-1) - 1) / 2, -1, 1))


def test_constants_match_mjcf():
  m = scene.bowl_model()
  for arm in scene.ARMS:
    for i, (link, joint) in enumerate(zip(viperx.LINK_NAMES, viperx.JOINT_NAMES)):
      b = m.body(f"{arm}/{link}")
      j = m.joint(f"{arm}/{joint}")
      np.testing.assert_allclose(b.pos, viperx.LINK_OFFSETS[i], atol=1e-12, err_msg=link)
      np.testing.assert_allclose(b.quat, [1, 0, 0, 0], atol=1e-12, err_msg=link)
      assert j.bodyid[0] == b.id
      np.testing.assert_allclose(j.pos, 0, atol=1e-12, err_msg=joint)
      np.testing.assert_allclose(j.axis, viperx.JOINT_AXES[i], atol=1e-12, err_msg=joint)
      np.testing.assert_allclose(j.range, [viperx.JOINT_LOWER[i], viperx.JOINT_UPPER[i]],
                                 atol=1e-12, err_msg=joint)
    gripper = m.body(f"{arm}/gripper_link").id
    np.testing.assert_allclose(m.site(f"{arm}/tcp").pos, viperx.TCP_OFFSET, atol=1e-12)
    assert m.site(f"{arm}/tcp").bodyid[0] == gripper
    for name, li, off in zip(viperx.KEYPOINT_NAMES, viperx.KEYPOINT_LINKS, viperx.KEYPOINT_OFFSETS):
      s = m.site(f"{arm}/{name}")
      assert s.bodyid[0] == m.body(f"{arm}/{viperx.LINK_NAMES[li]}").id, name
      np.testing.assert_allclose(s.pos, off, atol=1e-12, err_msg=name)
    for finger in scene.FINGER_JOINTS:
      np.testing.assert_allclose(m.joint(f"{arm}/{finger}").range, viperx.FINGER_RANGE, atol=1e-12)
  assert scene.ARM_JOINTS == viperx.JOINT_NAMES


def test_fk_matches_mujoco(model):
  m = model
  d = mujoco.MjData(m)
  rng = np.random.default_rng(0)
  qs = {arm: _random_q(rng, N_FK) for arm in scene.ARMS}
  T = {arm: viperx.T_world_base_from_model(m, arm) for arm in scene.ARMS}
  out = {arm: jax.device_get(fk_jit(jnp.asarray(qs[arm], jnp.float32), jnp.asarray(T[arm], jnp.float32)))
         for arm in scene.ARMS}
  for k in range(N_FK):
    for arm in scene.ARMS:
      _set_arm(m, d, arm, qs[arm][k])
    mujoco.mj_kinematics(m, d)
    for arm in scene.ARMS:
      o = out[arm]
      base = viperx.base_body_id(m, arm)
      np.testing.assert_allclose(viperx.T_world_base_from_data(d, base), T[arm], atol=1e-6)
      for i, link in enumerate(viperx.LINK_NAMES):
        b = m.body(f"{arm}/{link}").id
        np.testing.assert_allclose(o.link_T[k, i, :3, 3], d.xpos[b], atol=1e-5, err_msg=link)
        np.testing.assert_allclose(o.link_T[k, i, :3, :3], d.xmat[b].reshape(3, 3), atol=1e-5,
                                   err_msg=link)
      for i, name in enumerate(viperx.KEYPOINT_NAMES):
        np.testing.assert_allclose(o.keypoints[k, i], d.site_xpos[m.site(f"{arm}/{name}").id],
                                   atol=1e-5, err_msg=name)
      tcp = m.site(f"{arm}/tcp").id
      np.testing.assert_allclose(o.tcp_pos[k], d.site_xpos[tcp], atol=1e-5)
      np.testing.assert_allclose(o.tcp_rot[k], d.site_xmat[tcp].reshape(3, 3), atol=1e-5)


def test_base_pose_from_mjx_layout():
  """MJX data keeps xmat as (..., nbody, 3, 3) and may be batched over environments."""
  m = scene.bowl_model()
  d = mujoco.MjData(m)
  mujoco.mj_kinematics(m, d)
  b = viperx.base_body_id(m, "left")
  fake = type("D", (), {"xpos": np.stack([d.xpos] * 2), "xmat": np.stack([d.xmat.reshape(-1, 3, 3)] * 2)})
  T = viperx.T_world_base_from_data(fake, b)
  assert T.shape == (2, 4, 4)
  np.testing.assert_allclose(T[1], viperx.T_world_base_from_model(m, "left"), atol=1e-6)
  with pytest.raises(ValueError, match="no body 'middle/base_link'"):
    viperx.base_body_id(m, "middle")


@jax.jit
def _jacobians(q, T):
  """Analytic Jacobian (6, 6) and the same from autodiff of FK."""
  J, out = viperx.jacobian(q, T)
  J_pos = jax.jacfwd(lambda q: viperx.fk(q, T).tcp_pos)(q)
  dR = jax.jacfwd(lambda q: viperx.fk(q, T).tcp_rot)(q)  # (3, 3, 6)
  W = jnp.einsum("ijk,lj->kil", dR, out.tcp_rot)  # dR/dq_k R^T = skew(angular velocity of joint k)
  return J, jnp.concatenate([J_pos, jnp.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], 0)], 0)


def test_jacobian_matches_autodiff():
  T = jnp.asarray(viperx.T_world_base_from_model(scene.bowl_model(), "right"), jnp.float32)
  for q in _random_q(np.random.default_rng(1), 3):
    J, J_ad = _jacobians(jnp.asarray(q, jnp.float32), T)
    np.testing.assert_allclose(J, J_ad, atol=1e-5)


def test_fk_grad_finite_and_vmap_matches_batch():
  T = jnp.asarray(viperx.T_world_base_from_model(scene.bowl_model(), "left"), jnp.float32)
  qs = jnp.asarray(_random_q(np.random.default_rng(2), N_FK), jnp.float32)

  def loss(q, T):
    out = viperx.fk(q, T)
    return jnp.sum(out.keypoints**2) + jnp.sum(out.tcp_rot) + jnp.sum(out.tcp_pos)

  g_q, g_T = jax.jit(jax.grad(loss, argnums=(0, 1)))(qs[0], T)
  assert np.all(np.isfinite(g_q)) and np.all(np.isfinite(g_T)) and np.any(g_q != 0)
  v = jax.jit(jax.vmap(viperx.fk, in_axes=(0, None)))(qs, T)
  b = fk_jit(qs, T)
  assert v.link_T.shape == (N_FK, 6, 4, 4) and v.keypoints.shape == (N_FK, 4, 3)
  np.testing.assert_allclose(v.tcp_pos, b.tcp_pos, atol=1e-6)
  np.testing.assert_allclose(v.link_T, b.link_T, atol=1e-6)


def test_wrist_flip_keeps_tcp_pose():
  T = jnp.asarray(viperx.T_world_base_from_model(scene.bowl_model(), "left"), jnp.float32)
  q = jnp.asarray(_random_q(np.random.default_rng(4), N_FK), jnp.float32)
  a, b = fk_jit(q, T), fk_jit(jax.jit(ik.wrist_flip)(q), T)
  np.testing.assert_allclose(a.tcp_pos, b.tcp_pos, atol=1e-5)
  np.testing.assert_allclose(a.tcp_rot, b.tcp_rot, atol=1e-5)


@jax.jit
def _grasp_rot(tilt, azimuth, hint, ref_rot):
  return ik.match_closing_sign(ik.approach_rot(ik.tilted_down(tilt, azimuth), hint), ref_rot)


def test_approach_rot_frame():
  tilt, az = jnp.array([0.5, 0.0]), jnp.array([0.0, 1.0])
  hint = jnp.array([[0.0, 1, 0], [1.0, 0, 0]])
  R = _grasp_rot(tilt, az, hint, jnp.broadcast_to(jnp.eye(3), (2, 3, 3)))
  np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), (2, 3, 3)),
                             atol=1e-6)
  np.testing.assert_allclose(np.linalg.det(R), 1, atol=1e-6)
  np.testing.assert_allclose(R[0, :, 0], [np.sin(0.5), 0, -np.cos(0.5)], atol=1e-6)
  np.testing.assert_allclose(R[1, :, 0], [0, 0, -1], atol=1e-6)
  assert R[0, 1, 1] > 0.99 and R[1, 0, 1] > 0.99  # the closing axis follows the hint
  flipped = _grasp_rot(tilt, az, hint, -R)  # a reference closing the other way round
  np.testing.assert_allclose(flipped[..., :, 0], R[..., :, 0], atol=1e-7)
  np.testing.assert_allclose(flipped[..., :, 1], -R[..., :, 1], atol=1e-7)


def _workspace_grasps(arm, T, home):
  """(18, 3) grasp positions over the table on `arm`'s side and (18, 3, 3) rotations tilted 0.5 rad
  forward of straight down, fingers closing along world y (the sign nearest home's)."""
  side = 1.0 if arm == "left" else -1.0
  grid = np.stack(np.meshgrid([0.25, 0.4, 0.5], [0.05, 0.2, 0.35], [0.03, 0.08]), -1).reshape(-1, 3)
  n = len(grid)
  hint = jnp.broadcast_to(jnp.array([0.0, 1.0, 0.0]), (n, 3))
  home_rot = jnp.broadcast_to(fk_jit(home, T).tcp_rot, (n, 3, 3))
  return grid * np.array([1.0, side, 1.0]), _grasp_rot(jnp.full(n, 0.5), jnp.zeros(n), hint, home_rot)


@pytest.fixture(scope="module")
def ik_problems():
  """Both arms' IK problems in one batch (one compile): per arm N_IK random reachable targets (FK
  of uniform in-limit q), 18 workspace grasps, and one target 1.5 m in front of the base. Solved
  from home alone (jit of vmap) and from `default_seeds` (batched multistart)."""
  m = scene.bowl_model()
  rng = np.random.default_rng(5)
  rows = {}
  pos, rot, Ts, homes = [], [], [], []
  for arm in scene.ARMS:
    T = jnp.asarray(viperx.T_world_base_from_model(m, arm), jnp.float32)
    home = jnp.asarray(scene.HOME_ARM_QPOS[arm], jnp.float32)
    rand = fk_jit(jnp.asarray(_random_q(rng, N_IK), jnp.float32), T)
    g_pos, g_rot = _workspace_grasps(arm, T, home)
    home_tcp = fk_jit(home, T)
    far = np.asarray(T[:3, 3]) + np.array([1.5, 0.0, 0.0])
    start = sum(len(p) for p in pos)
    p = np.concatenate([rand.tcp_pos, g_pos, far[None]])
    pos.append(p)
    rot.append(np.concatenate([rand.tcp_rot, g_rot, home_tcp.tcp_rot[None]]))
    Ts.append(np.broadcast_to(T, (len(p), 4, 4)))
    homes.append(np.broadcast_to(home, (len(p), 6)))
    rows[arm] = {"random": slice(start, start + N_IK), "grasp": slice(start + N_IK, start + len(p) - 1),
                 "far": start + len(p) - 1}
  pos, rot, Ts, homes = (jnp.asarray(np.concatenate(x), jnp.float32) for x in (pos, rot, Ts, homes))
  seeds = jax.jit(ik.default_seeds)(homes, homes)
  from_home = jax.jit(jax.vmap(functools.partial(ik.ik, iters=40)))(pos, rot, homes, Ts)
  multi = jax.jit(functools.partial(ik.ik_multistart, iters=40))(pos, rot, seeds, Ts)
  return dict(m=m, rows=rows, pos=np.asarray(pos), rot=np.asarray(rot),
              from_home=jax.device_get(from_home), multi=jax.device_get(multi))


@pytest.mark.parametrize("arm", scene.ARMS)
def test_ik_random_reachable(ik_problems, arm):
  P = ik_problems
  rows = P["rows"][arm]["random"]
  home, multi = (jax.tree.map(lambda x: x[rows], P[k]) for k in ("from_home", "multi"))
  assert home.ok.mean() >= 0.8, home.ok.mean()
  assert multi.ok.mean() >= 0.95, multi.ok.mean()
  assert np.all(home.ok <= multi.ok)  # multistart includes home
  for res in (home, multi):
    assert np.all(np.isfinite(res.q))
    assert np.all(res.q >= viperx.JOINT_LOWER) and np.all(res.q <= viperx.JOINT_UPPER)
  # An independent check of every solution called ok: MuJoCo's own kinematics at the returned q.
  pos, rot = _mujoco_tcp(P["m"], arm, multi.q[multi.ok])
  assert np.linalg.norm(pos - P["pos"][rows][multi.ok], axis=-1).max() < ik.POS_TOL
  assert _rot_angle(rot, P["rot"][rows][multi.ok]).max() < ik.ROT_TOL
  np.testing.assert_array_less(multi.pos_err[multi.ok], ik.POS_TOL)
  np.testing.assert_array_less(multi.rot_err[multi.ok], ik.ROT_TOL)


@pytest.mark.parametrize("arm", scene.ARMS)
def test_ik_workspace_grasps_from_home(ik_problems, arm):
  """Grasp poses over the table tilted 0.5 rad forward, from home alone: what the expert asks."""
  P = ik_problems
  rows = P["rows"][arm]["grasp"]
  res = jax.tree.map(lambda x: x[rows], P["from_home"])
  assert res.ok.all(), P["pos"][rows][~res.ok]
  pos, rot = _mujoco_tcp(P["m"], arm, res.q)
  assert np.linalg.norm(pos - P["pos"][rows], axis=-1).max() < ik.POS_TOL
  assert _rot_angle(rot, P["rot"][rows]).max() < ik.ROT_TOL
  assert np.all(P["multi"].ok[rows])


@pytest.mark.parametrize("arm", scene.ARMS)
def test_ik_unreachable_reports_failure(ik_problems, arm):
  i = ik_problems["rows"][arm]["far"]
  for k in ("from_home", "multi"):
    res = jax.tree.map(lambda x: x[i], ik_problems[k])
    # The arm reaches about 0.75 m, so the closest it gets is about 0.75 m short.
    assert not res.ok and res.pos_err > 0.5, k
    assert np.all(res.q >= viperx.JOINT_LOWER) and np.all(res.q <= viperx.JOINT_UPPER)
