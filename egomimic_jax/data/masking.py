"""Visual masking of the EgoMimic paper: black out the robot arm or the human hand, draw a red line on top.

The paper prompts SAM2 with projected keypoints; here the masks come from kinematics, which a lab has
for both embodiments, and a learned masker can replace them behind the same `Masker` interface:

  robot: the ViperX link geometry (capsules and boxes of assets/viperx300s.xml) posed by forward
         kinematics and tested against every pixel's camera ray (exact silhouettes, no occlusion);
  hand:  spheres at the tracked hand points (21 landmarks and/or wrist and palm) and a forearm capsule
         reaching back from the wrist, tested the same way.

The overlay line runs from the gripper keypoint to the elbow keypoint for the robot and along the
diagonal of the hand mask's bounding box for the hand.

Frames: cameras are pinhole `K` (3, 3) in OpenCV axes (x right, y down, z forward) of the undistorted
image; `T_camera_world` maps world points into that frame. Pixel (u, v) = (column, row), pixel
centers at integers (as `cameras.intrinsics` and `geometry.project_pinhole` use them).

Everything is jnp and jit-able with the image size static. Mask functions take one image; vmap
them (as `KinematicRobotMasker` does) for batches.

The hand mask is checked on constructed hands only (tests/test_masking.py): the simulated human that
would give it a rendered ground truth does not exist yet.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol, runtime_checkable

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from egomimic_jax import geometry
from egomimic_jax.robots import viperx

RED = (255, 0, 0)
# Visual modes of the data ablations (train/methods.py data.mask, data.line): name -> (mask, line).
VISUAL_MODES = {
    "mask_line": (True, True),
    "no_line": (True, False),
    "no_line_no_mask": (False, False),
    "line_only": (False, True),
}

# Bodies whose poses the arm geometry hangs from: base_link, the six FK links, the two fingers.
BODY_NAMES = ("base_link",) + viperx.LINK_NAMES + ("left_finger_link", "right_finger_link")
_FINGER_BODIES = (7, 8)
_BIG = 1e9


# ----------------------------------------------------------------------------------------------
# Primitive silhouettes: which pixel rays hit a capsule or a box (camera frame).


def pixel_rays(K, height: int, width: int):
  """(H, W, 3) ray directions (z = 1) through pixel centers, OpenCV camera frame."""
  vv, uu = jnp.meshgrid(jnp.arange(height, dtype=jnp.float32), jnp.arange(width, dtype=jnp.float32),
                        indexing="ij")
  return geometry.unproject_pinhole(jnp.stack([uu, vv], -1), jnp.asarray(K, jnp.float32))


def capsule_hits(rays, p0, p1, radius):
  """Rays (P, 3) from the camera origin vs capsules (N,) with segment p0, p1 (N, 3) camera frame and
  radius (N,) -> (P, N) bool. A negative radius hits nothing (a slot for a missing point).

  A ray hits a capsule iff its distance to the segment is at most the radius. The squared distance
  from the ray's line to a segment point a + s b is a quadratic in s, minimized in closed form and
  clamped to the segment; the closest point must lie in front of the camera.
  """
  u = rays / jnp.linalg.norm(rays, axis=-1, keepdims=True)  # (P, 3)
  a, b = p0, p1 - p0  # (N, 3)
  au, bu = u @ a.T, u @ b.T  # (P, N)
  ab, bb = jnp.sum(a * b, -1), jnp.sum(b * b, -1)  # (N,)
  den = bb - bu * bu  # |b|^2 sin^2(angle(b, ray)) >= 0; 0 when the segment is along the ray
  s = jnp.where(den > 1e-12, -(ab - au * bu) / jnp.maximum(den, 1e-12), 0.0)
  s = jnp.clip(s, 0.0, 1.0)
  pu = au + s * bu  # projection of the closest segment point on the ray
  pp = jnp.sum(a * a, -1) + 2 * s * ab + s * s * bb  # |a + s b|^2
  d2 = pp - pu * pu
  return (d2 <= jnp.where(radius >= 0, radius * radius, -1.0)) & (pu > 0)


def box_hits(rays, center, rot, half):
  """Rays (P, 3) from the camera origin vs boxes: center (N, 3), rot (N, 3, 3) (columns = box axes
  in the camera frame), half sizes (N, 3) -> (P, N) bool, by the slab test in each box's frame."""
  o = -jnp.einsum("nji,nj->ni", rot, center)  # camera origin in the box frames (N, 3)
  d = jnp.einsum("nji,pj->pni", rot, rays)  # ray directions in the box frames (P, N, 3)
  safe = jnp.where(jnp.abs(d) < 1e-12, 1e-12, d)
  t0, t1 = (-half - o) / safe, (half - o) / safe
  # A ray parallel to a slab is inside it for all t or for none.
  inside = jnp.abs(o) <= half
  lo = jnp.where(jnp.abs(d) < 1e-12, jnp.where(inside, -_BIG, _BIG), jnp.minimum(t0, t1))
  hi = jnp.where(jnp.abs(d) < 1e-12, jnp.where(inside, _BIG, -_BIG), jnp.maximum(t0, t1))
  tmin, tmax = jnp.max(lo, -1), jnp.min(hi, -1)
  return (tmax >= jnp.maximum(tmin, 0.0))


def primitives_mask(K, height: int, width: int, capsules=None, boxes=None):
  """(H, W) bool union of capsule (p0, p1, radius) and box (center, rot, half) silhouettes, all in
  the camera frame (shapes as in `capsule_hits` / `box_hits`)."""
  rays = pixel_rays(K, height, width).reshape(-1, 3)
  out = jnp.zeros(rays.shape[0], bool)
  if capsules is not None:
    out = out | jnp.any(capsule_hits(rays, *capsules), -1)
  if boxes is not None:
    out = out | jnp.any(box_hits(rays, *boxes), -1)
  return out.reshape(height, width)


# ----------------------------------------------------------------------------------------------
# Robot arm.


class ArmGeometry(NamedTuple):
  """One ViperX arm's drawn geoms, each relative to its body in BODY_NAMES (numpy, static).

  cap_body (C,), cap_p0 / cap_p1 (C, 3), cap_radius (C,); box_body (B,), box_pos (B, 3),
  box_rot (B, 3, 3), box_half (B, 3); finger_pos (2, 3) and finger_axis (2, 3): each finger body's
  origin in gripper_link at slide 0 and its slide axis.
  """
  cap_body: np.ndarray
  cap_p0: np.ndarray
  cap_p1: np.ndarray
  cap_radius: np.ndarray
  box_body: np.ndarray
  box_pos: np.ndarray
  box_rot: np.ndarray
  box_half: np.ndarray
  finger_pos: np.ndarray
  finger_axis: np.ndarray


def arm_geometry(mj_model: mujoco.MjModel, arm: str = "left") -> ArmGeometry:
  """Read `arm`'s link geoms (compiled sizes and local poses) from a model with the rig's names
  ("left/shoulder_link", ...), e.g. `sim.scene.bowl_model()`. Both arms share one geometry."""
  m = mj_model
  bid = {}
  for k, name in enumerate(BODY_NAMES):
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{arm}/{name}")
    if i < 0:
      raise ValueError(f"arm_geometry: MjModel has no body '{arm}/{name}'; expected the ViperX "
                       f"bodies {BODY_NAMES} prefixed with '{arm}/'")
    bid[i] = k
  caps, boxes = [], []
  for g in range(m.ngeom):
    k = bid.get(int(m.geom_bodyid[g]))
    if k is None:
      continue
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, m.geom_quat[g])
    R = R.reshape(3, 3)
    pos, size = np.array(m.geom_pos[g]), np.array(m.geom_size[g])
    t = m.geom_type[g]
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
      caps.append((k, pos - R[:, 2] * size[1], pos + R[:, 2] * size[1], size[0]))
    elif t == mujoco.mjtGeom.mjGEOM_SPHERE:
      caps.append((k, pos, pos, size[0]))
    elif t == mujoco.mjtGeom.mjGEOM_BOX:
      boxes.append((k, pos, R, size))
    else:
      raise ValueError(f"arm_geometry: geom {g} of '{arm}' has type {t}; expected capsule, sphere "
                       "or box")
  fpos, faxis = [], []
  for name in BODY_NAMES[7:]:
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{arm}/{name}")
    j = m.body_jntadr[b]
    fpos.append(np.array(m.body_pos[b]))
    faxis.append(np.array(m.jnt_axis[j]))
  cat = lambda xs, i: np.array([x[i] for x in xs])
  return ArmGeometry(cap_body=cat(caps, 0).astype(np.int32), cap_p0=cat(caps, 1), cap_p1=cat(caps, 2),
                     cap_radius=cat(caps, 3), box_body=cat(boxes, 0).astype(np.int32),
                     box_pos=cat(boxes, 1), box_rot=cat(boxes, 2), box_half=cat(boxes, 3),
                     finger_pos=np.array(fpos), finger_axis=np.array(faxis))


def arm_body_poses(geom: ArmGeometry, q, finger, T_world_base):
  """(..., 9, 4, 4) world poses of BODY_NAMES. q: (..., 6) rad; finger: (...,) finger slide (m,
  viperx.FINGER_RANGE; both fingers mirror it; the gripper entry of the 14-dim qpos);
  T_world_base: (..., 4, 4)."""
  q = jnp.asarray(q, jnp.float32)
  out = viperx.fk(q, T_world_base)
  T_g = out.link_T[..., 5, :, :]
  fingers = []
  for i in range(2):
    off = (jnp.asarray(geom.finger_pos[i], jnp.float32)
           + jnp.asarray(finger, jnp.float32)[..., None] * jnp.asarray(geom.finger_axis[i], jnp.float32))
    fingers.append(T_g @ geometry.make_T(jnp.broadcast_to(jnp.eye(3), off.shape + (3,)), off))
  base = jnp.broadcast_to(jnp.asarray(T_world_base, jnp.float32), out.link_T[..., 0, :, :].shape)
  return jnp.concatenate([base[..., None, :, :], out.link_T,
                          jnp.stack(fingers, -3)], -3)


def arm_primitives(geom: ArmGeometry, body_T, T_camera_world, pad: float = 0.0):
  """The arm's capsules and boxes in the camera frame from body poses (..., 9, 4, 4).

  Returns ((p0, p1, radius), (center, rot, half)) with shapes (..., C, 3), (..., C, 3), (C,) and
  (..., B, 3), (..., B, 3, 3), (B, 3). `pad` (m) grows every geom, e.g. to cover calibration error.
  """
  T = jnp.asarray(T_camera_world, jnp.float32)[..., None, :, :] @ body_T  # (..., 9, 4, 4)
  Tc = T[..., geom.cap_body, :, :]
  p0 = geometry.apply_T(Tc, jnp.asarray(geom.cap_p0, jnp.float32))
  p1 = geometry.apply_T(Tc, jnp.asarray(geom.cap_p1, jnp.float32))
  Tb = T[..., geom.box_body, :, :]
  center = geometry.apply_T(Tb, jnp.asarray(geom.box_pos, jnp.float32))
  rot = Tb[..., :3, :3] @ jnp.asarray(geom.box_rot, jnp.float32)
  return ((p0, p1, jnp.asarray(geom.cap_radius + pad, jnp.float32)),
          (center, rot, jnp.asarray(geom.box_half + pad, jnp.float32)))


def robot_mask(geom: ArmGeometry, q, finger, T_world_base, T_camera_world, K, height: int,
               width: int, pad: float = 0.0):
  """(H, W) bool mask of the arms `A` in one image: q (A, 6), finger (A,), T_world_base (A, 4, 4),
  T_camera_world (4, 4), K (3, 3). vmap for batches."""
  body_T = arm_body_poses(geom, q, finger, T_world_base)
  caps, boxes = arm_primitives(geom, body_T, T_camera_world, pad)
  A = body_T.shape[0]
  flat = lambda x, k: x.reshape((-1,) + x.shape[k:])
  caps = (flat(caps[0], 2), flat(caps[1], 2), jnp.tile(caps[2], A))
  boxes = (flat(boxes[0], 2), flat(boxes[1], 2), jnp.tile(boxes[2], (A, 1)))
  return primitives_mask(K, height, width, caps, boxes)


def robot_line(q, T_world_base, T_camera_world, K):
  """(A, 2, 2) overlay line per arm in pixels: gripper keypoint then elbow keypoint, and (A,) bool
  whether both lie in front of the camera."""
  kp = viperx.fk(jnp.asarray(q, jnp.float32), T_world_base).keypoints  # (A, 4, 3) world
  ends = kp[..., jnp.array([3, 0]), :]  # gripper_kp, elbow_kp
  p_cam = geometry.apply_T(jnp.asarray(T_camera_world, jnp.float32)[None, None], ends)
  uv, z = geometry.project_pinhole(p_cam, jnp.asarray(K, jnp.float32))
  return uv, jnp.all(z > 0, -1)


# ----------------------------------------------------------------------------------------------
# Human hand.

HAND_LANDMARK_RADIUS = 0.01  # m, about a finger's half thickness
# Bones between the 21 landmarks in Aria MPS order (data_pipelines/aria/hand_tracking_results.py
# LANDMARK_NAMES: 0-4 fingertips thumb..pinky, 5 wrist, 6-7 thumb intermediate/distal, then
# proximal/intermediate/distal of index, middle, ring, pinky, 20 palm center): each finger is a chain
# from the wrist to its tip.
HAND_BONES = np.array([
    (5, 6), (6, 7), (7, 0),
    (5, 8), (8, 9), (9, 10), (10, 1),
    (5, 11), (11, 12), (12, 13), (13, 2),
    (5, 14), (14, 15), (15, 16), (16, 3),
    (5, 17), (17, 18), (18, 19), (19, 4),
])
HAND_RADIUS = 0.04  # m, the palm disc around the wrist and palm points
# Where a seated person's elbows are, relative to the eyes (m): below, beside (toward the hand's
# side) and behind, along gravity and the view's horizontal axes. Hand tracking gives no elbow;
# this guess (and `forearm_direction`) is the forearm both the simulated human and the kinematic
# hand mask use.
ELBOW_BELOW, ELBOW_BESIDE, ELBOW_BEHIND = 0.42, 0.22, 0.04
FOREARM_LENGTH = 0.27  # m, wrist to the end of what a head camera sees of it
FOREARM_RADIUS = 0.03  # m


def elbow_guess(eye, right, side: int, up=(0.0, 0.0, 1.0)):
  """(3,) rough elbow position of hand `side` (0 left, 1 right) from the eye position (3,) and the
  view's rightward axis (3,), in any frame where `up` (3,) is against gravity. jnp."""
  up = jnp.asarray(up, jnp.float32)
  right = jnp.asarray(right, jnp.float32)
  right = right - jnp.dot(right, up) * up
  right = right / jnp.maximum(jnp.linalg.norm(right), 1e-9)
  forward = jnp.cross(up, right)
  sign = jnp.where(jnp.asarray(side) == 1, 1.0, -1.0)
  return (jnp.asarray(eye, jnp.float32) + sign * ELBOW_BESIDE * right - ELBOW_BELOW * up
          - ELBOW_BEHIND * forward)


def forearm_direction(wrist, palm, elbow):
  """(3,) unit direction from the wrist toward the elbow: halfway between continuing the
  palm-to-wrist line and heading for the elbow (`elbow_guess`). jnp, any common frame."""
  n = lambda v: v / jnp.maximum(jnp.linalg.norm(v, axis=-1, keepdims=True), 1e-9)
  wrist = jnp.asarray(wrist, jnp.float32)
  return n(0.5 * n(wrist - jnp.asarray(palm, jnp.float32))
           + n(jnp.asarray(elbow, jnp.float32) - wrist))


def hand_mask(K, height: int, width: int, wrist, palm, landmarks=None, landmark_valid=None,
              forearm_dir=None, valid=True, hand_radius: float = HAND_RADIUS,
              landmark_radius: float = HAND_LANDMARK_RADIUS, forearm_length: float = FOREARM_LENGTH,
              forearm_radius: float = FOREARM_RADIUS):
  """(H, W) bool mask of one tracked hand in its camera frame (OpenCV axes, m).

  wrist, palm: (3,); landmarks: (21, 3) in MPS order (HAND_BONES) or None, landmark_valid (21,)
  bool; forearm_dir: (3,)
  direction from the wrist toward the elbow, default wrist - palm (the forearm continues the
  palm-to-wrist line); valid: () bool, False (missing hand, MPS confidence -1) gives an empty mask.
  Spheres (radius hand_radius) at the wrist and the palm, capsules (landmark_radius) along the
  finger bones between valid landmarks, and a capsule from the wrist back along the forearm; the
  silhouettes are exact, so the projected radius follows the depth.
  """
  wrist, palm = jnp.asarray(wrist, jnp.float32), jnp.asarray(palm, jnp.float32)
  if forearm_dir is None:
    forearm_dir = wrist - palm
  forearm_dir = jnp.asarray(forearm_dir, jnp.float32)
  forearm_dir = forearm_dir / jnp.maximum(jnp.linalg.norm(forearm_dir), 1e-9)
  p0 = [wrist, palm, wrist]
  p1 = [wrist, palm, wrist + forearm_length * forearm_dir]
  r = [hand_radius, hand_radius, forearm_radius]
  p0, p1, r = jnp.stack(p0), jnp.stack(p1), jnp.asarray(r, jnp.float32)
  if landmarks is not None:
    lm = jnp.asarray(landmarks, jnp.float32)
    lv = jnp.ones(lm.shape[0], bool) if landmark_valid is None else jnp.asarray(landmark_valid)
    a, b = HAND_BONES[:, 0], HAND_BONES[:, 1]
    p0, p1 = jnp.concatenate([p0, lm[a]]), jnp.concatenate([p1, lm[b]])
    r = jnp.concatenate([r, jnp.where(lv[a] & lv[b], landmark_radius, -1.0)])
  m = primitives_mask(K, height, width, capsules=(p0, p1, r))
  return m & jnp.asarray(valid, bool)


def bbox_diagonal(mask, direction=None):
  """(2, 2) pixels (u, v) of a diagonal of the mask's bounding box, and () bool: mask not empty.

  mask: (H, W) bool. Of the two diagonals, the one more parallel to `direction` (2,) pixels (e.g. the
  projected palm-to-wrist direction), else top-left to bottom-right.
  """
  H, W = mask.shape
  rows, cols = jnp.any(mask, 1), jnp.any(mask, 0)
  ar, ac = jnp.arange(H, dtype=jnp.float32), jnp.arange(W, dtype=jnp.float32)
  v0, v1 = jnp.min(jnp.where(rows, ar, H)), jnp.max(jnp.where(rows, ar, -1))
  u0, u1 = jnp.min(jnp.where(cols, ac, W)), jnp.max(jnp.where(cols, ac, -1))
  main = jnp.array([[u0, v0], [u1, v1]])
  anti = jnp.array([[u1, v0], [u0, v1]])
  if direction is not None:
    d = jnp.asarray(direction, jnp.float32)
    du, dv = u1 - u0, v1 - v0  # both diagonals have this length: compare plain dot products
    use_anti = jnp.abs(d[0] * -du + d[1] * dv) > jnp.abs(d[0] * du + d[1] * dv)
    main = jnp.where(use_anti, anti, main)
  return main, jnp.any(rows)


def hand_line(mask, wrist, palm, K):
  """(2, 2) overlay line of one hand (pixels) and () bool: the bounding-box diagonal of `mask`
  (H, W) closer to the projected palm-to-wrist direction (wrist, palm (3,) camera frame, K (3, 3))."""
  uv, _ = geometry.project_pinhole(jnp.stack([jnp.asarray(palm, jnp.float32),
                                              jnp.asarray(wrist, jnp.float32)]),
                                   jnp.asarray(K, jnp.float32))
  return bbox_diagonal(mask, uv[1] - uv[0])


# ----------------------------------------------------------------------------------------------
# Overlay.


def line_mask(height: int, width: int, line_pts, thickness, valid=True):
  """(H, W) bool pixels within thickness / 2 of segments line_pts (2, 2) or (L, 2, 2) pixels (u, v);
  valid () or (L,) bool drops lines (an arm out of view, a missing hand)."""
  pts = jnp.asarray(line_pts, jnp.float32).reshape(-1, 2, 2)
  valid = jnp.broadcast_to(jnp.asarray(valid, bool).reshape(-1), pts.shape[:1])
  vv, uu = jnp.meshgrid(jnp.arange(height, dtype=jnp.float32), jnp.arange(width, dtype=jnp.float32),
                        indexing="ij")
  p = jnp.stack([uu, vv], -1)[..., None, :]  # (H, W, 1, 2)
  a, b = pts[:, 0], pts[:, 1]
  ab = b - a
  s = jnp.clip(jnp.sum((p - a) * ab, -1) / jnp.maximum(jnp.sum(ab * ab, -1), 1e-9), 0.0, 1.0)
  d = jnp.linalg.norm(p - (a + s[..., None] * ab), axis=-1)  # (H, W, L)
  return jnp.any((d <= jnp.asarray(thickness, jnp.float32) / 2) & valid, -1)


def line_thickness(height: int, width: int) -> float:
  """Line thickness (pixels) scaled with the image: 3 px at 240 x 320, at least 1."""
  return max(1.0, 3.0 * min(height, width) / 240.0)


def overlay(image, mask, line_pts, thickness, line_valid=True, *, draw_mask: bool = True,
            draw_line: bool = True):
  """The paper's overlay: masked pixels black, then a red line on top.

  image: (H, W, 3) uint8; mask: (H, W) bool; line_pts: (2, 2) or (L, 2, 2) pixels (u, v);
  thickness: pixels; line_valid: () or (L,) bool. draw_mask / draw_line (static) select the
  ablations (see VISUAL_MODES and `overlay_mode`). Returns (H, W, 3) uint8.
  """
  img = jnp.asarray(image, jnp.uint8)
  H, W = img.shape[:2]
  if draw_mask:
    img = jnp.where(jnp.asarray(mask, bool)[..., None], jnp.uint8(0), img)
  if draw_line:
    lm = line_mask(H, W, line_pts, thickness, line_valid)
    img = jnp.where(lm[..., None], jnp.asarray(RED, jnp.uint8), img)
  return img


def overlay_mode(image, mask, line_pts, thickness, line_valid=True, mode: str = "mask_line"):
  """`overlay` with a VISUAL_MODES name: "mask_line", "no_line" (mask only), "no_line_no_mask"
  (identity), "line_only"."""
  if mode not in VISUAL_MODES:
    raise ValueError(f"overlay_mode: mode '{mode}'; expected one of {sorted(VISUAL_MODES)}")
  draw_mask, draw_line = VISUAL_MODES[mode]
  return overlay(image, mask, line_pts, thickness, line_valid, draw_mask=draw_mask,
                 draw_line=draw_line)


# ----------------------------------------------------------------------------------------------
# Masker interface.


@runtime_checkable
class Masker(Protocol):
  """Makes embodiment masks for a batch of images.

  images: (N, H, W, 3) uint8; context: a mapping of per-image arrays the masker needs (kinematics,
  calibration, prompts). Returns (N, H, W) bool. A SAM2 masker would take its point prompts from the
  same context (e.g. projected keypoints, see `robot_line`).
  """

  def __call__(self, images, context: dict[str, Any]) -> jax.Array: ...


class KinematicRobotMasker:
  """Masks the robot arms from their kinematics (see `robot_mask`).

  context: q (N, A, 6) rad, finger (N, A) m, T_world_base (N, A, 4, 4) or (A, 4, 4),
  T_camera_world (N, 4, 4) or (4, 4), K (N, 3, 3) or (3, 3). The images only give the size.
  """

  def __init__(self, geom: ArmGeometry, pad: float = 0.0):
    self.geom, self.pad = geom, pad

  def __call__(self, images, context):
    N, H, W = images.shape[:3]
    c = {k: jnp.asarray(context[k], jnp.float32)
         for k in ("q", "finger", "T_world_base", "T_camera_world", "K")}
    full = {"q": 3, "finger": 2, "T_world_base": 4, "T_camera_world": 3, "K": 3}
    axes = tuple(0 if c[k].ndim == full[k] else None
                 for k in ("q", "finger", "T_world_base", "T_camera_world", "K"))
    fn = lambda q, f, tb, tc, k: robot_mask(self.geom, q, f, tb, tc, k, H, W, self.pad)
    return jax.vmap(fn, in_axes=axes)(c["q"], c["finger"], c["T_world_base"], c["T_camera_world"],
                                      c["K"])

  def lines(self, context):
    """(N, A, 2, 2) overlay lines and (N, A) validity for the same context."""
    c = {k: jnp.asarray(context[k], jnp.float32) for k in ("q", "T_world_base", "T_camera_world", "K")}
    full = {"q": 3, "T_world_base": 4, "T_camera_world": 3, "K": 3}
    axes = tuple(0 if c[k].ndim == full[k] else None for k in full)
    return jax.vmap(robot_line, in_axes=axes)(*(c[k] for k in full))
