"""Renderer tests: shapes and batching on tiny images; agreement with MuJoCo's OpenGL renderer.

Set EGOMIMIC_RENDER_PNG=<folder> to also write, per camera, our RGB and colored segmentation beside
MuJoCo's (top: RGB ours | MuJoCo; bottom: segmentation ours | MuJoCo).
"""

from __future__ import annotations

import dataclasses
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from egomimic_jax.sim import objects, render, scene, segmentation  # noqa: E402

SMALL = (48, 64)
FULL = (240, 320)  # the IoU tests need objects of more than a few pixels
_render = jax.jit(render.render_cameras, static_argnums=0)  # one compile per RenderModel


def _adr(m, joint):
  return m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)]


def posed_data(m, toy_xy=(0.35, -0.12), bowl_xy=(0.38, 0.08), yaw=(0.3, 0.0), arm_delta=0.0):
  """MjData in the home pose (arms and grippers in the head camera's view), objects on the table."""
  d = mujoco.MjData(m)
  for arm in scene.ARMS:
    for j, q in zip(scene.arm_joint_names(arm), scene.HOME_ARM_QPOS[arm]):
      d.qpos[_adr(m, j)] = q + arm_delta
    for f in scene.FINGER_JOINTS:
      d.qpos[_adr(m, f"{arm}/{f}")] = scene.HOME_FINGER
  toy = next(t for t in objects.TOYS if np.isclose(
      t.sphere_r, m.geom_size[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "toy_sphere"), 0]))
  quat = lambda a: [np.cos(a / 2), 0, 0, np.sin(a / 2)]
  d.qpos[_adr(m, "toy"):_adr(m, "toy") + 7] = [*toy_xy, toy.rest_z, *quat(yaw[0])]
  d.qpos[_adr(m, "bowl"):_adr(m, "bowl") + 7] = [*bowl_xy, 0.0, *quat(yaw[1])]
  mujoco.mj_forward(m, d)
  return d


def toy_under_tcp(m, arm="right"):
  """Data with the toy on the table where `arm`'s gripper points (its approach axis meets the
  table): the gripper is above the toy, as just before a grasp."""
  d = posed_data(m)
  site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{arm}/tcp")
  tcp, approach = d.site_xpos[site], d.site_xmat[site].reshape(3, 3)[:, 0]
  rest_z = d.qpos[_adr(m, "toy") + 2]
  p = tcp + (rest_z - tcp[2]) / approach[2] * approach
  return posed_data(m, toy_xy=tuple(p[:2]), bowl_xy=(0.40, 0.10))


def ours(rm, m, d):
  geoms = render.Geoms(d.geom_xpos, d.geom_xmat, m.geom_size, m.geom_rgba)
  rgb, depth, seg = _render(rm, geoms, render.cameras_from_data(rm, d))
  return np.asarray(rgb), np.asarray(depth), np.asarray(seg)


@pytest.fixture(scope="module")
def base_model():
  return scene.bowl_model(0, 0)


@pytest.fixture(scope="module")
def small_rm(base_model):
  return render.build(base_model, *SMALL)


@pytest.fixture(scope="module")
def full_rm(base_model):
  return render.build(base_model, *FULL)


@pytest.fixture(scope="module")
def mj_renderer():
  """renderer(model, height, width) -> a mujoco.Renderer, one per model and size, closed at the end."""
  made = {}

  def get(m, height=FULL[0], width=FULL[1]):
    key = (id(m), height, width)
    if key not in made:
      made[key] = mujoco.Renderer(m, height, width)
    return made[key]

  try:  # only the GL context is probed: an error of the scene or of a real render must fail
    mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8).close()
  except Exception as e:  # no display, no EGL device, missing libraries
    pytest.skip(f"MuJoCo's OpenGL renderer is unavailable (MUJOCO_GL="
                f"{os.environ.get('MUJOCO_GL')}): {e}")
  yield get
  for r in made.values():
    r.close()


def mujoco_images(r, m, d, cam):
  """MuJoCo's rgb, depth and geom-id segmentation (-1 = no geom) for camera `cam` of (m, d)."""
  opt = mujoco.MjvOption()
  opt.sitegroup[:] = 0  # sites are not part of camera images
  r.update_scene(d, cam, scene_option=opt)
  rgb = r.render().copy()
  r.enable_depth_rendering()
  r.update_scene(d, cam, scene_option=opt)
  depth = r.render().copy()
  r.disable_depth_rendering()
  r.enable_segmentation_rendering()
  r.update_scene(d, cam, scene_option=opt)
  s = r.render().copy()
  r.disable_segmentation_rendering()
  seg = np.where(s[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), s[..., 0], -1)
  return rgb, depth, seg


def maybe_write_png(name, rgb, seg, ref_rgb, ref_seg):
  folder = os.environ.get("EGOMIMIC_RENDER_PNG")
  if not folder:
    return
  from PIL import Image
  os.makedirs(folder, exist_ok=True)
  palette = (np.random.default_rng(0).uniform(40, 255, (256, 3))).astype(np.uint8)
  palette[-1] = 0  # seg -1: black
  top = np.concatenate([rgb, ref_rgb], 1)
  bottom = np.concatenate([palette[seg], palette[ref_seg]], 1)
  Image.fromarray(np.concatenate([top, bottom], 0)).save(os.path.join(folder, f"{name}.png"))


def compare(rm, r, m, d, cam, name):
  """Per-class IoU and depth error of our camera `cam` against MuJoCo's."""
  rgb, depth, seg = ours(rm, m, d)
  ref_rgb, ref_depth, ref_seg = mujoco_images(r(m), m, d, cam)
  maybe_write_png(name, rgb[cam], seg[cam], ref_rgb, ref_seg)
  table = segmentation.class_table(m)
  pred, ref = table[seg[cam]], table[ref_seg]
  ious = {c: segmentation.iou(pred, ref, c) for c in range(1, len(segmentation.CLASS_NAMES))}
  same = (seg[cam] == ref_seg) & (ref_seg >= 0)
  err = np.abs(depth[cam] - ref_depth)[same]
  return ious, err, pred


# ---- static description and API -------------------------------------------------------------------
def test_geom_classes(base_model):
  cls = segmentation.geom_classes(base_model)
  counts = np.bincount(cls, minlength=7)
  # table; 6 links per arm; housing, its cap and 2 pads per arm; toy 2; bowl 2 + 8; wall, torso, neck
  assert counts.tolist() == [0, 1, 12, 8, 2, 10, 3]
  name = lambda g: mujoco.mj_id2name(base_model, mujoco.mjtObj.mjOBJ_GEOM, g)
  assert {name(g) for g in np.flatnonzero(cls == segmentation.GRIPPER)} >= {
      "left/gripper_housing", "left/left_pad", "right/right_pad"}


def test_build_groups_by_type(small_rm, base_model):
  types = [base_model.geom_type[g] for g in small_rm.geom_ids]
  assert types == sorted(types, key=render.SUPPORTED_TYPES.index)
  assert len(small_rm.geom_ids) == base_model.ngeom  # every geom is visible in this scene
  assert small_rm.znear == pytest.approx(base_model.vis.map.znear * base_model.stat.extent)
  hash(small_rm)  # a jit static argument


def test_shapes_and_ranges(small_rm, base_model):
  d = posed_data(base_model)
  rgb, depth, seg = ours(small_rm, base_model, d)
  assert rgb.shape == (3, *SMALL, 3) and rgb.dtype == np.uint8
  assert depth.shape == (3, *SMALL) and depth.dtype == np.float32
  assert seg.shape == (3, *SMALL) and seg.dtype == np.int32
  assert set(np.unique(seg)) <= set(small_rm.geom_ids) | {-1}
  hit = seg >= 0
  assert np.all(depth[hit] > small_rm.znear) and np.all(depth[~hit] == small_rm.zfar)
  assert rgb[hit].max() > 100  # lit, not black


def test_key_barrier_changes_nothing(small_rm, base_model):
  """RenderModel.key_barrier only keeps XLA from fusing across the nearest-hit key."""
  d = posed_data(base_model)
  plain = ours(small_rm, base_model, d)
  barrier = ours(dataclasses.replace(small_rm, key_barrier=True), base_model, d)
  for a, b in zip(plain, barrier):
    np.testing.assert_array_equal(a, b)


def test_batch_overrides(small_rm, base_model):
  """Per-environment sizes, colors, hiding (alpha 0) and lights in one vmapped call."""
  m, d = base_model, posed_data(base_model)
  gid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)
  sphere, capsule = gid("toy_sphere"), gid("toy_capsule")
  n_env = 4  # chunks of 2 through lax.map; env 3 repeats env 0
  size = np.stack([m.geom_size] * n_env).astype(np.float32)
  rgba = np.stack([m.geom_rgba] * n_env).astype(np.float32)
  size[1, sphere, 0] *= 2.0  # env 1: a bigger ball
  rgba[1, sphere] = rgba[1, capsule] = (0.1, 0.9, 0.1, 1.0)  # and green
  rgba[2, sphere, 3] = rgba[2, capsule, 3] = 0.0  # env 2: toy hidden
  b = lambda x: jnp.broadcast_to(jnp.asarray(x, jnp.float32), (n_env,) + np.shape(x))
  geoms = render.Geoms(b(d.geom_xpos), b(d.geom_xmat), jnp.asarray(size), jnp.asarray(rgba))
  cams = jax.tree.map(b, render.cameras_from_data(small_rm, d, [0]))
  # Per-environment light as the environment keeps it (a dict of some fields); the rest is shared.
  base = render.as_light(small_rm)
  light = dict(dir=b(base.dir), diffuse=jnp.array([0.6, 0.6, 0.0, 0.6]),
               ambient=jnp.full((n_env,), 0.35))
  fn = jax.jit(lambda g, c, l: render.render_batch(small_rm, g, c, l, chunk=2))
  rgb, depth, seg = (np.asarray(x)[:, 0] for x in fn(geoms, cams, light))
  assert rgb.shape == (n_env, *SMALL, 3)
  assert np.array_equal(rgb[3], rgb[0]) and np.array_equal(seg[3], seg[0])
  assert np.array_equal(rgb[3], rgb[0]) and np.array_equal(seg[3], seg[0])
  toy = [np.isin(s, [sphere, capsule]) for s in seg]
  assert toy[0].sum() > 0 and toy[1].sum() > 2 * toy[0].sum() and toy[2].sum() == 0
  px = rgb[1][toy[1]].astype(int)
  assert np.all(px[:, 1] > px[:, 0])  # green toy
  table = seg == gid("table")
  both = table[0] & table[2]
  assert rgb[2][both].mean() < 0.8 * rgb[0][both].mean()  # env 2 has no key light
  # A dict of some fields (as the environment keeps it) fills the rest from the model.
  d_light = render.as_light(small_rm, dict(dir=jnp.array([0.0, 0.0, -1.0]), diffuse=0.5))
  assert d_light.diffuse == 0.5 and np.allclose(d_light.headlight, base.headlight)


def test_shadows_darken_under_an_occluder():
  xml = """<mujoco><visual><headlight active="0"/></visual><worldbody>
    <light directional="true" dir="0 0 -1" diffuse="1 1 1"/>
    <geom name="floor" type="plane" size="0 0 1" rgba="1 1 1 1"/>
    <geom name="ball" type="sphere" size="0.1" pos="0 0 0.3" rgba="1 0 0 1"/>
    <camera name="side" pos="0.8 0 0.6" xyaxes="0 1 0 -0.6 0 0.8"/></worldbody></mujoco>"""
  m = mujoco.MjModel.from_xml_string(xml)
  d = mujoco.MjData(m)
  mujoco.mj_forward(m, d)
  out = {}
  for shadows in (False, True):
    rm = render.build(m, 24, 32, shadows=shadows)
    geoms = render.Geoms(d.geom_xpos, d.geom_xmat, m.geom_size, m.geom_rgba)
    out[shadows] = [np.asarray(x)[0] for x in
                    _render(rm, geoms, render.cameras_from_data(rm, d))]
  floor = out[False][2] == 0
  dark = floor & (out[True][0][..., 0] < 0.5 * out[False][0][..., 0])
  assert dark.sum() > 0  # the ball's shadow on the floor
  assert np.array_equal(out[False][2], out[True][2])  # shadows change colors only


# ---- agreement with MuJoCo's renderer ---------------------------------------------------------------
@pytest.mark.gl
def test_primitives_match_mujoco(mj_renderer):
  """Every supported type, including ellipsoid and cylinder, against MuJoCo on a small scene."""
  xml = """<mujoco><visual><global offwidth="64" offheight="48"/></visual><worldbody>
    <geom type="plane" size="0 0 1" rgba="0.6 0.6 0.6 1"/>
    <geom type="plane" size="0.2 0.1 1" pos="0 -0.5 0.3" euler="0.3 0 0" rgba="0 1 1 1"/>
    <geom type="sphere" size="0.1" pos="0.3 0.2 0.1" rgba="1 0 0 1"/>
    <geom type="capsule" size="0.05 0.12" pos="-0.2 0.3 0.1" euler="0.5 1.2 0" rgba="0 1 0 1"/>
    <geom type="box" size="0.1 0.05 0.08" pos="0 0 0.1" euler="0.2 0.3 0.4" rgba="0 0 1 1"/>
    <geom type="ellipsoid" size="0.12 0.06 0.04" pos="0.3 -0.2 0.15" euler="0.4 0 0.7" rgba="1 1 0 1"/>
    <geom type="cylinder" size="0.06 0.1" pos="-0.3 -0.2 0.15" euler="0.9 0.2 0" rgba="1 0 1 1"/>
    <camera name="c" pos="0.9 0 0.75" xyaxes="0 1 0 -0.6 0 0.8" fovy="60"/></worldbody></mujoco>"""
  m = mujoco.MjModel.from_xml_string(xml)
  d = mujoco.MjData(m)
  mujoco.mj_forward(m, d)
  rm = render.build(m, *SMALL)
  seg_ours = ours(rm, m, d)
  ref_rgb, ref_depth, ref_seg = mujoco_images(mj_renderer(m, *SMALL), m, d, 0)
  rgb, depth, seg = (x[0] for x in seg_ours)
  maybe_write_png("primitives", rgb, seg, ref_rgb, ref_seg)
  for g in range(1, m.ngeom):
    a, b = seg == g, ref_seg == g
    assert b.sum() > 10, f"geom {g} barely visible in the reference"
    assert (a & b).sum() / (a | b).sum() > 0.85, f"geom {g} (type {m.geom_type[g]})"
  same = (seg == ref_seg) & (seg >= 0)
  assert (seg == ref_seg).mean() > 0.97
  assert np.median(np.abs(depth - ref_depth)[same]) < 1e-3


CASES = [  # (toy, bowl, toy_xy, bowl_xy, yaws, arm joint offset)
    (0, 0, (0.35, -0.12), (0.38, 0.08), (0.3, 0.0), 0.0),
    (1, 1, (0.30, -0.25), (0.45, 0.02), (1.2, 0.4), 0.05),
    (3, 2, (0.45, -0.05), (0.30, 0.05), (-0.7, 0.2), -0.05),
]


@pytest.mark.gl
@pytest.mark.parametrize("toy,bowl,toy_xy,bowl_xy,yaws,arm_delta", CASES)
def test_head_camera_matches_mujoco(full_rm, mj_renderer, toy, bowl, toy_xy, bowl_xy, yaws,
                                    arm_delta):
  m = scene.bowl_model(toy, bowl)  # same geom structure as full_rm's model: sizes differ
  d = posed_data(m, toy_xy, bowl_xy, yaws, arm_delta)
  cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "cam_high")
  ious, err, pred = compare(full_rm, mj_renderer, m, d, cam, f"cam_high_toy{toy}_bowl{bowl}")
  for c in (segmentation.TABLE, segmentation.ARM, segmentation.GRIPPER, segmentation.TOY,
            segmentation.BOWL):
    assert ious[c] >= 0.95, (segmentation.CLASS_NAMES[c], ious)
  assert np.median(err) < 1e-3 and np.percentile(err, 99) < 5e-3
  # Both grippers in view, and the toy and the bowl.
  gripper_geoms = segmentation.geom_classes(m) == segmentation.GRIPPER
  _, _, seg = ours(full_rm, m, d)
  for arm in scene.ARMS:
    bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{arm}/{b}")
              for b in segmentation.GRIPPER_BODIES]
    arm_gripper = np.flatnonzero(gripper_geoms & np.isin(m.geom_bodyid, bodies))
    assert np.isin(seg[cam], arm_gripper).sum() > 50, arm


@pytest.mark.gl
def test_wrist_camera_sees_fingers_and_toy(full_rm, mj_renderer, base_model):
  m = base_model
  d = toy_under_tcp(m, "right")
  cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "right/wrist_cam")
  ious, err, pred = compare(full_rm, mj_renderer, m, d, cam, "right_wrist_cam_over_toy")
  for c in (segmentation.TABLE, segmentation.GRIPPER, segmentation.TOY):
    assert ious[c] >= 0.95, (segmentation.CLASS_NAMES[c], ious)
  assert np.mean(pred == segmentation.TOY) > 0.01
  _, _, seg = ours(full_rm, m, d)
  pads = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"right/{p}") for p in ("left_pad", "right_pad")]
  for p in pads:
    assert np.sum(seg[cam] == p) > 20, "finger pad not in view"
  assert np.median(err) < 1e-3
  # Write the other cameras' comparison images too, for a look.
  for other in ("cam_high", "left/wrist_cam"):
    compare(full_rm, mj_renderer, m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, other),
            other.replace("/", "_") + "_over_toy")


def test_no_host_transfers(small_rm, base_model):
  """Once compiled, rendering device arrays moves nothing between host and device."""
  m, d = base_model, posed_data(base_model)
  geoms = jax.device_put(render.Geoms(d.geom_xpos.astype(np.float32), d.geom_xmat.astype(
      np.float32), m.geom_size.astype(np.float32), m.geom_rgba.astype(np.float32)))
  cams = jax.device_put(jax.tree.map(np.asarray, render.cameras_from_data(small_rm, d)))
  jax.block_until_ready(_render(small_rm, geoms, cams))
  with jax.transfer_guard("disallow"):
    jax.block_until_ready(_render(small_rm, geoms, cams))
