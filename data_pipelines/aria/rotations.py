"""float64 numpy rotations in the quaternion order of MPS files (qx, qy, qz, qw).

The library's geometry module works in jax.numpy with (w, x, y, z) quaternions; the readers here stay
in float64 numpy so that 1 kHz poses and integer timestamps round-trip exactly.
"""

from __future__ import annotations

import numpy as np


def quat_xyzw_to_mat(q: np.ndarray) -> np.ndarray:
  """(..., 4) quaternion (x, y, z, w), normalized here -> (..., 3, 3) rotation matrix."""
  q = np.asarray(q, np.float64)
  q = q / np.linalg.norm(q, axis=-1, keepdims=True)
  x, y, z, w = np.moveaxis(q, -1, 0)
  return np.stack([
      np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
      np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
      np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
  ], -2)


def mat_to_quat_xyzw(R: np.ndarray) -> np.ndarray:
  """(..., 3, 3) rotation matrix -> (..., 4) unit quaternion (x, y, z, w) with w >= 0."""
  R = np.asarray(R, np.float64)
  m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
  # Pick the numerically largest component per matrix, then derive the others from it.
  t = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22,
                1 - m00 - m11 + m22], -1)
  k = np.argmax(t, -1)
  s = np.sqrt(np.maximum(np.take_along_axis(t, k[..., None], -1)[..., 0], 1e-300)) * 2
  d21, d02, d10 = R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]
  a01, a02, a12 = R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1]
  cand = np.stack([
      np.stack([d21 / s, d02 / s, d10 / s, s / 4], -1),
      np.stack([s / 4, a01 / s, a02 / s, d21 / s], -1),
      np.stack([a01 / s, s / 4, a12 / s, d02 / s], -1),
      np.stack([a02 / s, a12 / s, s / 4, d10 / s], -1),
  ], -2)
  q = np.take_along_axis(cand, k[..., None, None], -2)[..., 0, :]
  q = q * np.where(q[..., 3:] < 0, -1.0, 1.0)
  return q / np.linalg.norm(q, axis=-1, keepdims=True)


def make_T(R: np.ndarray, t: np.ndarray) -> np.ndarray:
  """(..., 3, 3) rotation and (..., 3) translation -> (..., 4, 4) transform."""
  R = np.asarray(R, np.float64)
  T = np.zeros(R.shape[:-2] + (4, 4))
  T[..., :3, :3] = R
  T[..., :3, 3] = t
  T[..., 3, 3] = 1.0
  return T


def inv_T(T: np.ndarray) -> np.ndarray:
  """Inverse of rigid (..., 4, 4) transforms."""
  Rt = np.swapaxes(T[..., :3, :3], -1, -2)
  return make_T(Rt, -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


def slerp_xyzw(q0: np.ndarray, q1: np.ndarray, alpha: np.ndarray) -> np.ndarray:
  """Spherical interpolation of (..., 4) unit quaternions at fractions (...) in [0, 1].

  Takes the short arc (flips q1 when q0 . q1 < 0); falls back to normalized lerp for nearly equal
  rotations where the slerp weights are ill-conditioned.
  """
  q0 = np.asarray(q0, np.float64)
  q1 = np.asarray(q1, np.float64)
  alpha = np.asarray(alpha, np.float64)[..., None]
  dot = np.sum(q0 * q1, -1, keepdims=True)
  q1 = np.where(dot < 0, -q1, q1)
  dot = np.clip(np.abs(dot), -1.0, 1.0)
  theta = np.arccos(dot)
  sin = np.sin(theta)
  small = sin < 1e-8
  safe = np.where(small, 1.0, sin)
  w0 = np.where(small, 1 - alpha, np.sin((1 - alpha) * theta) / safe)
  w1 = np.where(small, alpha, np.sin(alpha * theta) / safe)
  q = w0 * q0 + w1 * q1
  return q / np.linalg.norm(q, axis=-1, keepdims=True)


def rot_log(R: np.ndarray) -> np.ndarray:
  """(..., 3, 3) rotation -> (..., 3) rotation vector (axis * angle in radians), for angles < pi."""
  R = np.asarray(R, np.float64)
  cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)
  angle = np.arccos(cos)
  v = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                R[..., 1, 0] - R[..., 0, 1]], -1)
  sin = np.sin(angle)
  small = sin < 1e-9
  scale = np.where(small, 0.5, angle / (2 * np.where(small, 1.0, sin)))
  return v * scale[..., None]
