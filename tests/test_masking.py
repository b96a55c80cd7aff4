"""Masking: kinematic robot masks against the renderer's segmentation, hand masks on constructed
hands, the overlay and its ablation modes.

EGOMIMIC_MASK_PNG=<folder> writes image | mask | overlay strips of the simulated poses.
"""

import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from egomimic_jax import geometry
from egomimic_jax.data import masking
from egomimic_jax.robots import viperx
from egomimic_jax.sim import cameras, render, scene, segmentation

H, W = 120, 160
# Jitted once per image size: eager jnp would compile every op on its own.
hand_mask = jax.jit(masking.hand_mask, static_argnums=(1, 2))
primitives_mask = jax.jit(masking.primitives_mask, static_argnums=(1, 2))


@pytest.fixture(scope="module")
def sim():
  m = scene.bowl_model()
  jid = lambda n: m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)]
  qadr = {a: np.array([jid(f"{a}/{j}") for j in scene.ARM_JOINTS]) for a in scene.ARMS}
  fadr = {a: np.array([jid(f"{a}/{j}") for j in scene.FINGER_JOINTS]) for a in scene.ARMS}
  return m, qadr, fadr


def _random_states(m, qadr, fadr, n, seed=0):
  """n MjData with both arms at home + N(0, 0.3 rad) joint noise and random finger openings."""
  rng = np.random.default_rng(seed)
  out = []
  for _ in range(n):
    d = mujoco.MjData(m)
    q, f = [], []
    for a in scene.ARMS:
      qa = np.clip(np.array(scene.HOME_ARM_QPOS[a]) + rng.normal(0, 0.3, 6), viperx.JOINT_LOWER,
                   viperx.JOINT_UPPER)
      fa = rng.uniform(*viperx.FINGER_RANGE)
      d.qpos[qadr[a]], d.qpos[fadr[a]] = qa, fa
      q.append(qa)
      f.append(fa)
    mujoco.mj_forward(m, d)
    out.append((d, np.stack(q), np.array(f)))
  return out


def test_arm_geometry_reads_the_model(sim):
  m = sim[0]
  g = masking.arm_geometry(m, "right")
  assert len(g.cap_body) == 5 and len(g.box_body) == 5  # links; base, housing, mount, two pads
  np.testing.assert_allclose(g.finger_axis, [[0, 1, 0], [0, -1, 0]])
  # The upper arm capsule's ends are the XML's fromto.
  k = list(g.cap_body).index(2)
  ends = sorted([tuple(np.round(g.cap_p0[k], 6)), tuple(np.round(g.cap_p1[k], 6))])
  np.testing.assert_allclose(ends, [[0, 0, 0], [0.05955, 0, 0.3]], atol=1e-6)
  with pytest.raises(ValueError, match="no body 'middle/base_link'"):
    masking.arm_geometry(m, "middle")


def test_robot_mask_matches_rendered_segmentation(sim):
  """Kinematic mask vs the renderer's arm + gripper pixels on the head camera, per arm and both."""
  m, qadr, fadr = sim
  rm = render.build(m, H, W)
  cls = segmentation.class_table(m)
  side = np.full(m.ngeom + 1, -1)  # arm index of each geom, -1 for the rest and the background
  for g in range(m.ngeom):
    body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g]) or ""
    for k, a in enumerate(scene.ARMS):
      side[g] = k if body.startswith(a + "/") and cls[g] in (segmentation.ARM, segmentation.GRIPPER) \
          else side[g]
  geom = masking.arm_geometry(m)
  cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, cameras.HEAD)
  K = cameras.intrinsics(m.cam_fovy[cid], H, W)
  T_wb = np.stack([viperx.T_world_base_from_model(m, a) for a in scene.ARMS])
  light = render.as_light(rm)
  rend = jax.jit(lambda xpos, xmat, cpos, cmat: render.render(
      rm, render.Geoms(xpos, xmat, jnp.asarray(m.geom_size), jnp.asarray(m.geom_rgba)),
      render.Camera(cpos, cmat, jnp.float32(m.cam_fovy[cid])), light))
  # One arm per call (A = 1) so one compile serves the per-arm masks and their union.
  mask_fn = jax.jit(lambda q, f, tb, tc: masking.robot_mask(geom, q, f, tb, tc, K, H, W))
  iou = {a: [] for a in scene.ARMS + ("both",)}
  recall = []
  strips = []
  for d, q, f in _random_states(m, qadr, fadr, 6):
    rgb, _, seg = rend(d.geom_xpos, d.geom_xmat, d.cam_xpos[cid], d.cam_xmat[cid])
    seg_side = side[np.asarray(seg)]
    T_cw = np.linalg.inv(cameras.T_world_camera_cv(d.cam_xpos[cid], d.cam_xmat[cid]))
    masks = [np.asarray(mask_fn(q[k:k + 1], f[k:k + 1], T_wb[k:k + 1], T_cw)) for k in range(2)]
    for k, a in enumerate(scene.ARMS):
      gt = seg_side == k
      iou[a].append((gt & masks[k]).sum() / (gt | masks[k]).sum())
    gt, pred = seg_side >= 0, masks[0] | masks[1]
    iou["both"].append((gt & pred).sum() / (gt | pred).sum())
    recall.append((gt & pred).sum() / gt.sum())
    if os.environ.get("EGOMIMIC_MASK_PNG"):
      lines, valid = masking.robot_line(q, T_wb, T_cw, K)
      over = masking.overlay(rgb, pred, lines, masking.line_thickness(H, W), valid)
      strips.append(np.concatenate([np.asarray(rgb), np.repeat(pred[..., None] * 255, 3, -1)
                                    .astype(np.uint8), np.asarray(over)], 1))
  means = {a: float(np.mean(v)) for a, v in iou.items()}
  print("robot mask IoU vs segmentation", means, "recall", float(np.mean(recall)))
  assert all(v >= 0.8 for v in means.values()), means
  # The kinematic mask covers what the renderer shows of the arm; the rest of the union is the
  # arm hidden behind the rig (torso, decor), which a kinematic mask cannot know.
  assert np.mean(recall) > 0.97
  if strips:
    from PIL import Image
    folder = os.environ["EGOMIMIC_MASK_PNG"]
    os.makedirs(folder, exist_ok=True)
    Image.fromarray(np.concatenate(strips, 0)).save(os.path.join(folder, "robot_masks.png"))


def test_masker_batches_like_single_images(sim):
  m, qadr, fadr = sim
  geom = masking.arm_geometry(m)
  masker = masking.KinematicRobotMasker(geom)
  assert isinstance(masker, masking.Masker)
  cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, cameras.HEAD)
  h, w = 30, 40
  K = cameras.intrinsics(m.cam_fovy[cid], h, w)
  T_wb = np.stack([viperx.T_world_base_from_model(m, a) for a in scene.ARMS])
  states = _random_states(m, qadr, fadr, 2, seed=1)
  T_cw = np.stack([np.linalg.inv(cameras.T_world_camera_cv(d.cam_xpos[cid], d.cam_xmat[cid]))
                   for d, _, _ in states])
  ctx = dict(q=np.stack([s[1] for s in states]), finger=np.stack([s[2] for s in states]),
             T_world_base=T_wb, T_camera_world=T_cw, K=K)
  masks = jax.jit(masker)(np.zeros((2, h, w, 3), np.uint8), ctx)
  assert masks.shape == (2, h, w) and masks.dtype == bool
  one_fn = jax.jit(lambda q, f, tc: masking.robot_mask(geom, q, f, T_wb, tc, K, h, w))
  for i in range(2):
    one = one_fn(ctx["q"][i], ctx["finger"][i], T_cw[i])
    np.testing.assert_array_equal(masks[i], one)
  lines, valid = jax.jit(masker.lines)(ctx)
  assert lines.shape == (2, 2, 2, 2) and bool(jnp.all(valid))


def test_sphere_silhouette_is_exact():
  """A sphere at depth z projects to a disc of radius f r / sqrt(z^2 - r^2) around its center."""
  K = np.array([[100.0, 0, 49.5], [0, 100.0, 49.5], [0, 0, 1]])
  c, r = np.array([0.0, 0.0, 0.5]), 0.1
  mask = primitives_mask(K, 100, 100, capsules=(c[None], c[None], np.array([r])))
  rad = 100 * r / np.sqrt(0.5 ** 2 - r ** 2)
  vv, uu = np.mgrid[:100, :100]
  dist = np.hypot(uu - 49.5, vv - 49.5)
  assert np.all(np.asarray(mask)[dist < rad - 0.5]) and not np.any(np.asarray(mask)[dist > rad + 0.5])


def test_box_silhouette():
  """An axis-aligned box facing the camera covers the projection of its front face."""
  K = np.array([[100.0, 0, 49.5], [0, 100.0, 49.5], [0, 0, 1]])
  center, half = np.array([0.0, 0.0, 1.0]), np.array([0.2, 0.1, 0.05])
  mask = np.asarray(primitives_mask(K, 100, 100, boxes=(center[None], np.eye(3)[None],
                                                                   half[None])))
  # Front face at z = 0.95: u in 49.5 +- 100 * 0.2 / 0.95.
  vv, uu = np.mgrid[:100, :100]
  inside = (np.abs(uu - 49.5) < 100 * 0.2 / 0.95 - 0.5) & (np.abs(vv - 49.5) < 100 * 0.1 / 0.95 - 0.5)
  outside = (np.abs(uu - 49.5) > 100 * 0.2 / 0.95 + 0.5) | (np.abs(vv - 49.5) > 100 * 0.1 / 0.95 + 0.5)
  assert mask[inside].all() and not mask[outside].any()


def _synthetic_hand(depth):
  """A flat hand in the camera frame, fingers along +x: wrist, palm 8 cm beyond it, and the 21
  landmarks in MPS order (masking.HAND_BONES)."""
  wrist = np.array([-0.04, 0.0, depth])
  palm = wrist + [0.05, 0, 0]
  lm = np.zeros((21, 3))
  lm[5], lm[20] = wrist, palm
  # Per finger (thumb..pinky): its landmark chain from the knuckle to the tip.
  chains = [(6, 7, 0), (8, 9, 10, 1), (11, 12, 13, 2), (14, 15, 16, 3), (17, 18, 19, 4)]
  for chain, y in zip(chains, np.linspace(-0.045, 0.035, 5)):
    start = wrist + [0.03 if len(chain) == 3 else 0.08, y, 0]
    for j, k in enumerate(chain):
      lm[k] = start + [0.025 * j, 0, 0]
  return wrist, palm, lm


def test_hand_mask_on_a_constructed_hand():
  K = np.array([[120.0, 0, 79.5], [0, 120.0, 59.5], [0, 0, 1]])
  wrist, palm, lm = _synthetic_hand(0.5)
  mask = np.asarray(hand_mask(K, H, W, wrist, palm, lm))
  uv, _ = geometry.project_pinhole(jnp.asarray(lm), jnp.asarray(K))
  uv = np.round(np.asarray(uv)).astype(int)
  assert mask[uv[:, 1], uv[:, 0]].all()
  # The forearm reaches back 25 cm from the wrist (wrist - palm points along -x).
  fa, _ = geometry.project_pinhole(jnp.asarray(wrist + [-0.2, 0, 0]), jnp.asarray(K))
  assert mask[int(round(float(fa[1]))), int(round(float(fa[0])))]
  # Twice as far: about a quarter of the area.
  wrist2, palm2, lm2 = _synthetic_hand(1.0)
  far = np.asarray(hand_mask(K, H, W, wrist2, palm2, lm2))
  assert 0.15 < far.sum() / mask.sum() < 0.35
  # A missing hand masks nothing; invalid landmarks are dropped.
  assert not np.asarray(hand_mask(K, H, W, wrist, palm, lm, valid=False)).any()
  lv = np.ones(21, bool)
  lv[:5] = False  # no fingertips: the last bone of every finger goes
  fewer = np.asarray(hand_mask(K, H, W, wrist, palm, lm, landmark_valid=lv))
  assert fewer.sum() < mask.sum()
  # The line runs along the bounding box diagonal closer to the palm-to-wrist direction.
  vs, us = np.nonzero(mask)
  line, ok = masking.bbox_diagonal(jnp.asarray(mask), direction=jnp.array([-1.0, -0.2]))
  assert bool(ok)
  np.testing.assert_allclose(np.asarray(line), [[us.min(), vs.min()], [us.max(), vs.max()]])
  line, _ = masking.bbox_diagonal(jnp.asarray(mask), direction=jnp.array([-1.0, 0.2]))
  np.testing.assert_allclose(np.asarray(line), [[us.max(), vs.min()], [us.min(), vs.max()]])
  assert not bool(masking.bbox_diagonal(jnp.zeros((H, W), bool))[1])
  # The hand's own direction: palm to wrist runs along -u, straight across: either diagonal is
  # as parallel; the line spans the box's width.
  line, ok = masking.hand_line(jnp.asarray(mask), wrist, palm, K)
  assert bool(ok) and abs(float(line[1, 0] - line[0, 0])) == us.max() - us.min()


def test_overlay_and_modes():
  rng = np.random.default_rng(0)
  img = rng.integers(1, 255, (H, W, 3), dtype=np.uint8)
  mask = np.zeros((H, W), bool)
  mask[20:60, 30:90] = True
  line = np.array([[30.0, 20.0], [89.0, 59.0]])
  th = masking.line_thickness(H, W)
  f = jax.jit(masking.overlay_mode, static_argnames="mode")
  full = np.asarray(f(img, mask, line, th, mode="mask_line"))
  assert full.dtype == np.uint8 and full.shape == img.shape
  red = np.all(full == masking.RED, -1)
  assert red[20, 30] and red[59, 89] and red[40, 60]
  assert np.all(full[mask & ~red] == 0) and np.array_equal(full[~mask & ~red], img[~mask & ~red])
  # Thickness: 1.5 px at 120 x 160, so about 1.5 px per unit length of line.
  assert 0.8 * 1.5 * np.hypot(59, 39) < red.sum() < 2.5 * 1.5 * np.hypot(59, 39)
  only_mask = np.asarray(f(img, mask, line, th, mode="no_line"))
  assert np.all(only_mask[mask] == 0) and np.array_equal(only_mask[~mask], img[~mask])
  np.testing.assert_array_equal(np.asarray(f(img, mask, line, th, mode="no_line_no_mask")), img)
  only_line = np.asarray(f(img, mask, line, th, mode="line_only"))
  np.testing.assert_array_equal(np.all(only_line == masking.RED, -1), red)
  # An invalid line draws nothing; several lines draw each.
  np.testing.assert_array_equal(np.asarray(masking.overlay(img, mask, line, th, False,
                                                           draw_mask=False)), img)
  two = np.asarray(masking.overlay(img, mask, np.stack([line, line[::-1] + [0, 40]]), th))
  assert np.all(two == masking.RED, -1).sum() > red.sum() * 1.5
  with pytest.raises(ValueError, match="expected one of"):
    masking.overlay_mode(img, mask, line, th, mode="nope")
