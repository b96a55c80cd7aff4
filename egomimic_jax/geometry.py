"""SE(3) and quaternion helpers, frame changes and camera models (jax.numpy, batched over leading axes).

Conventions (as in Project Aria tools and MuJoCo):
- `T_a_b` is a (..., 4, 4) homogeneous transform mapping points in frame b to frame a.
- Quaternions are (w, x, y, z), unit norm, Hamilton product (MuJoCo's order).
- Rotation matrices are (..., 3, 3) with columns = axes of the child frame in the parent frame.
- Camera frames follow OpenCV for pinhole/fisheye models (x right, y down, z forward); MuJoCo cameras
  look along -z with y up, and `T_mjcam_cv` converts.

Every function works on numpy inputs too and is differentiable under jax.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

# OpenCV camera frame (x right, y down, z forward) expressed in MuJoCo's (x right, y up, z backward).
# numpy, not jax: a module-level jax array would start the XLA backend at import, before a
# multi-host run's jax.distributed.initialize() may run.
T_MJCAM_CV = np.array([[1.0, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]])


def quat_mul(a, b):
  """Hamilton product a*b of (..., 4) quaternions (w, x, y, z)."""
  aw, ax, ay, az = jnp.moveaxis(a, -1, 0)
  bw, bx, by, bz = jnp.moveaxis(b, -1, 0)
  return jnp.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                    aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


def quat_conj(q):
  return q * jnp.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def quat_to_mat(q):
  """(..., 4) unit quaternion -> (..., 3, 3) rotation matrix."""
  q = q / jnp.linalg.norm(q, axis=-1, keepdims=True)
  w, x, y, z = jnp.moveaxis(q, -1, 0)
  return jnp.stack([
      jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
      jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
      jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
  ], -2)


def mat_to_quat(R):
  """(..., 3, 3) rotation matrix -> (..., 4) quaternion with w >= 0 (branch-free, jit-safe)."""
  m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
  w = jnp.sqrt(jnp.maximum(0.0, 1 + m00 + m11 + m22)) / 2
  x = jnp.sqrt(jnp.maximum(0.0, 1 + m00 - m11 - m22)) / 2
  y = jnp.sqrt(jnp.maximum(0.0, 1 - m00 + m11 - m22)) / 2
  z = jnp.sqrt(jnp.maximum(0.0, 1 - m00 - m11 + m22)) / 2
  x = jnp.copysign(x, R[..., 2, 1] - R[..., 1, 2])
  y = jnp.copysign(y, R[..., 0, 2] - R[..., 2, 0])
  z = jnp.copysign(z, R[..., 1, 0] - R[..., 0, 1])
  q = jnp.stack([w, x, y, z], -1)
  return q / jnp.linalg.norm(q, axis=-1, keepdims=True)


def axis_angle_to_mat(axis, angle):
  """Rodrigues: unit (..., 3) axis and (...) angle -> (..., 3, 3)."""
  axis = jnp.asarray(axis)
  angle = jnp.asarray(angle)[..., None, None]
  K = skew(axis)
  eye = jnp.eye(3, dtype=K.dtype)
  return eye + jnp.sin(angle) * K + (1 - jnp.cos(angle)) * (K @ K)


def skew(v):
  """(..., 3) -> (..., 3, 3) with skew(v) @ u == cross(v, u)."""
  x, y, z = jnp.moveaxis(jnp.asarray(v), -1, 0)
  o = jnp.zeros_like(x)
  return jnp.stack([jnp.stack([o, -z, y], -1), jnp.stack([z, o, -x], -1),
                    jnp.stack([-y, x, o], -1)], -2)


def rot_log(R):
  """(..., 3, 3) rotation -> (..., 3) rotation vector (axis * angle); stable near identity."""
  cos = jnp.clip((jnp.trace(R, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)
  angle = jnp.arccos(cos)
  v = jnp.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                 R[..., 1, 0] - R[..., 0, 1]], -1)
  sin = jnp.sin(angle)
  small = sin < 1e-6
  scale = jnp.where(small, 0.5, angle / (2 * jnp.where(small, 1.0, sin)))
  return v * scale[..., None]


def make_T(R, t):
  """Rotation (..., 3, 3) and translation (..., 3) -> (..., 4, 4)."""
  R = jnp.asarray(R)
  t = jnp.asarray(t)
  top = jnp.concatenate([R, t[..., :, None]], -1)
  bottom = jnp.broadcast_to(jnp.array([0.0, 0, 0, 1], dtype=top.dtype), top.shape[:-2] + (1, 4))
  return jnp.concatenate([top, bottom], -2)


def pose_to_T(pos, quat):
  """Position (..., 3) and quaternion (..., 4) -> (..., 4, 4)."""
  return make_T(quat_to_mat(quat), pos)


def inv_T(T):
  """Inverse of a rigid (..., 4, 4) transform."""
  R = T[..., :3, :3]
  t = T[..., :3, 3]
  Rt = jnp.swapaxes(R, -1, -2)
  return make_T(Rt, -jnp.einsum("...ij,...j->...i", Rt, t))


def apply_T(T, p):
  """Apply (..., 4, 4) to points (..., 3); broadcasting T over extra point axes is the caller's."""
  return jnp.einsum("...ij,...j->...i", T[..., :3, :3], p) + T[..., :3, 3]


def pinhole_intrinsics(fx, fy, cx, cy):
  return jnp.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def fovy_to_focal(fovy_deg, height):
  """MuJoCo's vertical field of view (degrees) -> focal length in pixels for an image `height` tall."""
  return 0.5 * height / jnp.tan(jnp.deg2rad(fovy_deg) / 2)


def project_pinhole(p_cam, K):
  """Points (..., 3) in an OpenCV camera frame -> pixels (..., 2) and depth (...) along z."""
  z = p_cam[..., 2]
  zs = jnp.where(jnp.abs(z) < 1e-9, 1e-9, z)
  u = K[..., 0, 0] * p_cam[..., 0] / zs + K[..., 0, 2]
  v = K[..., 1, 1] * p_cam[..., 1] / zs + K[..., 1, 2]
  return jnp.stack([u, v], -1), z


def unproject_pinhole(uv, K):
  """Pixels (..., 2) -> unit-depth rays (..., 3) in the OpenCV camera frame (z = 1)."""
  x = (uv[..., 0] - K[..., 0, 2]) / K[..., 0, 0]
  y = (uv[..., 1] - K[..., 1, 2]) / K[..., 1, 1]
  return jnp.stack([x, y, jnp.ones_like(x)], -1)


# --- Fisheye624: Project Aria's FisheyeRadTanThinPrism camera model --------------------------------
# Parameters (..., 15): f, cx, cy, k0..k5, p0, p1, s0..s3 (one focal length, as Aria calibrations
# store it), or (..., 16) with fx, fy first. For a point (x, y, z) in the camera frame (OpenCV axes):
#   a, b = x / z, y / z;  r = |(a, b)|;  th = atan(r)
#   radial:  (xr, yr) = th (1 + k0 th^2 + k1 th^4 + ... + k5 th^12) (a, b) / r
#   rd2 = xr^2 + yr^2
#   tangential: + 2 (xr p0 + yr p1) (xr, yr) + rd2 (p0, p1)
#   thin prism: + (s0 rd2 + s1 rd2^2, s2 rd2 + s3 rd2^2)
#   pixel = f * distorted + (cx, cy)
# Unprojection inverts the tangential/thin-prism part with 2-D Newton steps and the radial
# polynomial with 1-D Newton steps; a fixed step count keeps it jit-friendly.

from jax import lax  # noqa: E402


def _fisheye624_split(params):
  params = jnp.asarray(params)
  off = params.shape[-1] - 15  # 0: single focal length, 1: fx, fy
  f = params[..., 0:1 + off]
  c = params[..., 1 + off:3 + off]
  k = params[..., 3 + off:9 + off]
  p = params[..., 9 + off:11 + off]
  s = params[..., 11 + off:15 + off]
  return f, c, k, p, s


def _fisheye624_tangential_prism(xr, p, s):
  """(..., 2) radially distorted coordinates -> (..., 2) after tangential and thin-prism terms."""
  rd2 = jnp.sum(xr * xr, -1, keepdims=True)
  tang = 2 * jnp.sum(xr * p, -1, keepdims=True) * xr + rd2 * p
  prism = jnp.stack([s[..., 0] * rd2[..., 0] + s[..., 1] * rd2[..., 0] ** 2,
                     s[..., 2] * rd2[..., 0] + s[..., 3] * rd2[..., 0] ** 2], -1)
  return xr + tang + prism


def fisheye624_project(p_cam, params):
  """Points (..., 3) in the camera frame -> pixels (..., 2) through the Fisheye624 model.

  Points are expected in front of the camera (z > 0); the model is symmetric in the sign of z.
  `params` (15,) or (16,) broadcasts against the point batch.
  """
  p_cam = jnp.asarray(p_cam)
  f, c, k, p, s = _fisheye624_split(params)
  z = p_cam[..., 2:3]
  ab = p_cam[..., :2] / jnp.where(jnp.abs(z) < 1e-12, 1e-12, z)
  r = jnp.sqrt(jnp.sum(ab * ab, -1, keepdims=True))
  th = jnp.arctan(r)
  th2 = th * th
  poly = 1 + sum(k[..., i:i + 1] * th2 ** (i + 1) for i in range(6))
  th_div_r = jnp.where(r < 1e-9, 1.0, th / jnp.where(r < 1e-9, 1.0, r))
  xr = poly * th_div_r * ab
  return f * _fisheye624_tangential_prism(xr, p, s) + c


def fisheye624_unproject(uv, params, newton_steps: int = 12):
  """Pixels (..., 2) -> rays (..., 3) in the camera frame with z = 1 (like `unproject_pinhole`).

  Valid for viewing angles below 90 degrees (all of Aria's RGB image circle). 12 Newton steps reach
  float32 precision (~1e-4 px) over the image circle of Aria's cameras.
  """
  uv = jnp.asarray(uv)
  f, c, k, p, s = _fisheye624_split(params)
  target = (uv - c) / f
  p0, p1 = p[..., 0], p[..., 1]
  s0, s1, s2, s3 = s[..., 0], s[..., 1], s[..., 2], s[..., 3]

  def tangential_step(_, xr):
    x, y = xr[..., 0], xr[..., 1]
    rd2 = x * x + y * y
    j00 = 1 + 6 * x * p0 + 2 * y * p1 + 2 * x * s0 + 4 * x * rd2 * s1
    j01 = 2 * x * p1 + 2 * y * p0 + 2 * y * s0 + 4 * y * rd2 * s1
    j10 = 2 * x * p1 + 2 * y * p0 + 2 * x * s2 + 4 * x * rd2 * s3
    j11 = 1 + 2 * x * p0 + 6 * y * p1 + 2 * y * s2 + 4 * y * rd2 * s3
    e = target - _fisheye624_tangential_prism(xr, p, s)
    det = j00 * j11 - j01 * j10
    return xr + jnp.stack([(j11 * e[..., 0] - j01 * e[..., 1]) / det,
                           (-j10 * e[..., 0] + j00 * e[..., 1]) / det], -1)

  xr = lax.fori_loop(0, newton_steps, tangential_step, target)
  rho = jnp.sqrt(jnp.sum(xr * xr, -1))

  def radial_step(_, th):
    th2 = th * th
    val = th * (1 + sum(k[..., i] * th2 ** (i + 1) for i in range(6)))
    der = 1 + sum((2 * i + 3) * k[..., i] * th2 ** (i + 1) for i in range(6))
    step = (rho - val) / jnp.where(jnp.abs(der) < 1e-12, 1e-12, der)
    return jnp.clip(th + step, 0.0, 0.999 * jnp.pi / 2)

  th = lax.fori_loop(0, newton_steps, radial_step, rho)
  scale = jnp.where(rho < 1e-12, 1.0, jnp.tan(th) / jnp.where(rho < 1e-12, 1.0, rho))
  ab = xr * scale[..., None]
  return jnp.concatenate([ab, jnp.ones_like(ab[..., :1])], -1)
