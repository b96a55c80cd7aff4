"""Inverse kinematics of the ViperX 300 S TCP: batched damped least squares (Levenberg-Marquardt).

Every function works on any leading batch shape `...` and runs a fixed number of iterations inside
`lax.fori_loop`, so it jits once, vmaps, and costs the same for every target. A solution is `ok` only
when the TCP is within tolerance of the target and the joints are within limits; callers must check
`ok` (an unreachable target returns the closest configuration found, with ok=False).

Frames: targets are in the world frame, like `viperx.fk`; `T_world_base` (..., 4, 4) is the arm's
base pose. The TCP rotation's columns are (approach, closing, normal), see `approach_rot`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from egomimic_jax.robots import viperx

POS_TOL = 2e-3  # m
ROT_TOL = 2e-2  # rad
ROT_WEIGHT = 0.2  # m/rad in the least-squares cost: 0.1 rad counts like 2 cm

# The limits as float32, rounded inward: float32(3.14158) is above 3.14158, and a solution must be
# within the float64 limits the simulator checks.
_LOWER = np.float32(viperx.JOINT_LOWER)
_LOWER = np.where(_LOWER < viperx.JOINT_LOWER, np.nextafter(_LOWER, np.float32(np.inf)), _LOWER)
_UPPER = np.float32(viperx.JOINT_UPPER)
_UPPER = np.where(_UPPER > viperx.JOINT_UPPER, np.nextafter(_UPPER, np.float32(-np.inf)), _UPPER)


class IKResult(NamedTuple):
  """q: (..., 6) rad, within limits. pos_err: (...) m. rot_err: (...) rad. ok: (...) bool.
  iters: (...) int32, iterations until the tolerances were first met (the budget when never)."""
  q: jnp.ndarray
  pos_err: jnp.ndarray
  rot_err: jnp.ndarray
  ok: jnp.ndarray
  iters: jnp.ndarray


def approach_rot(approach_dir, closing_dir_hint):
  """TCP rotation (..., 3, 3) whose x column is `approach_dir` (..., 3) and whose y column (the
  fingers' closing axis) is `closing_dir_hint` (..., 3) made orthogonal to it (Gram-Schmidt).
  The hint must not be parallel to the approach direction."""
  x = approach_dir / jnp.linalg.norm(approach_dir, axis=-1, keepdims=True)
  y = closing_dir_hint - jnp.sum(closing_dir_hint * x, -1, keepdims=True) * x
  y = y / jnp.linalg.norm(y, axis=-1, keepdims=True)
  return jnp.stack([x, y, jnp.cross(x, y)], -1)


def match_closing_sign(target_rot, ref_rot):
  """(..., 3, 3) target TCP rotations, turned half a turn about their approach axis where that
  brings their closing axis closer to `ref_rot`'s (..., 3, 3), e.g. the current TCP rotation. A
  parallel-jaw grasp is the same either way; the matching one needs less wrist_rotate travel."""
  flip = jnp.sum(target_rot[..., :, 1] * ref_rot[..., :, 1], -1) < 0
  return jnp.where(flip[..., None, None], target_rot * jnp.array([1.0, -1.0, -1.0]), target_rot)


def tilted_down(tilt, azimuth):
  """(...) tilt from straight down and (...) azimuth (rad, world yaw of the tilt) -> (..., 3) unit
  approach directions. tilt=0 is straight down; azimuth=0 leans the approach forward (+x)."""
  s = jnp.sin(tilt)
  return jnp.stack([s * jnp.cos(azimuth), s * jnp.sin(azimuth), -jnp.cos(tilt)], -1)


def _rot_vec(R):
  """(..., 3, 3) -> (..., 3) axis * angle. The angle comes from atan2, which keeps full float32
  precision near zero (arccos of the trace loses it) so the tolerance test can be trusted."""
  v = jnp.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                 R[..., 1, 0] - R[..., 0, 1]], -1)
  s2 = jnp.linalg.norm(v, axis=-1)  # 2 sin(angle)
  c2 = jnp.trace(R, axis1=-2, axis2=-1) - 1  # 2 cos(angle)
  angle = jnp.arctan2(s2, c2)
  small = s2 < 1e-7
  scale = jnp.where(small, 0.5, angle / jnp.where(small, 1.0, s2))
  return v * scale[..., None], angle


def wrap_and_clip(q):
  """(..., 6) -> the same poses with full-turn joints wrapped to [-pi, pi), then clipped to limits."""
  wrapped = jnp.where(jnp.asarray(viperx.JOINT_WRAPS), jnp.mod(q + jnp.pi, 2 * jnp.pi) - jnp.pi, q)
  return jnp.clip(wrapped, _LOWER, _UPPER)


def _residual(q, target_pos, target_rot, T_world_base, rot_weight):
  """Weighted world-frame residual (..., 6) = (position error, rot_weight * rotation vector), its
  Jacobian d(residual)/dq (..., 6, 6), and the unweighted errors (m, rad)."""
  J, out = viperx.jacobian(q, T_world_base)
  dp = target_pos - out.tcp_pos
  dr, angle = _rot_vec(target_rot @ jnp.swapaxes(out.tcp_rot, -1, -2))
  w = jnp.array([1.0, 1, 1, rot_weight, rot_weight, rot_weight], q.dtype)
  # The world-frame rotation vector moves with the angular velocity (exactly so near the target),
  # so the geometric Jacobian is the residual's Jacobian up to that first-order approximation.
  return jnp.concatenate([dp, dr], -1) * w, J * w[:, None], jnp.linalg.norm(dp, axis=-1), angle


def ik(target_pos, target_rot, q_init, T_world_base, *, iters: int = 40,
       rot_weight: float = ROT_WEIGHT, max_step: float = 0.5, wrap: bool = True,
       pos_tol: float = POS_TOL, rot_tol: float = ROT_TOL) -> IKResult:
  """Solve fk(q, T_world_base).tcp_{pos,rot} = target from q_init.

  target_pos: (..., 3) m, world. target_rot: (..., 3, 3) world. q_init: (..., 6). T_world_base:
  (..., 4, 4). All broadcast against each other.
  rot_weight: meters per radian in the least-squares cost.
  max_step: largest joint change per iteration (rad), keeps each step where the linearization holds.
  wrap: let full-turn joints cross +-pi (more targets solved, but q may be 2 pi away from q_init on
  such a joint; trajectory code should compare with the previous q).

  Each iteration solves (J^T J + lam I) dq = J^T r, projects q + dq onto the limits and keeps it only
  if the cost fell; lam shrinks after a kept step (Gauss-Newton speed near the solution) and grows
  after a rejected one (short gradient steps near singularities and limits).
  """
  target_pos = jnp.asarray(target_pos, jnp.float32)
  target_rot = jnp.asarray(target_rot, jnp.float32)
  T_world_base = jnp.asarray(T_world_base, jnp.float32)
  q0 = jnp.asarray(q_init, jnp.float32)
  batch = jnp.broadcast_shapes(target_pos.shape[:-1], target_rot.shape[:-2], q0.shape[:-1],
                               T_world_base.shape[:-2])
  q0 = jnp.broadcast_to(q0, batch + (6,))
  project = wrap_and_clip if wrap else (lambda q: jnp.clip(q, _LOWER, _UPPER))
  q0 = project(q0)

  def residual(q):
    return _residual(q, target_pos, target_rot, T_world_base, rot_weight)

  def converged(pe, re):
    return (pe < pos_tol) & (re < rot_tol)

  def body(i, carry):
    q, r, J, lam, pe, re, n_conv = carry
    JtJ = jnp.swapaxes(J, -1, -2) @ J
    g = jnp.einsum("...ji,...j->...i", J, r)
    dq = jnp.linalg.solve(JtJ + lam[..., None, None] * jnp.eye(6), g[..., None])[..., 0]
    dq = dq * jnp.minimum(1.0, max_step / (jnp.max(jnp.abs(dq), -1, keepdims=True) + 1e-12))
    q_c = project(q + dq)
    r_c, J_c, pe_c, re_c = residual(q_c)
    better = jnp.sum(r_c**2, -1) < jnp.sum(r**2, -1)

    def keep(new, old):
      return jnp.where(better.reshape(better.shape + (1,) * (new.ndim - better.ndim)), new, old)

    q, r, J, pe, re = (keep(q_c, q), keep(r_c, r), keep(J_c, J), keep(pe_c, pe), keep(re_c, re))
    lam = jnp.clip(jnp.where(better, lam * 0.3, lam * 4.0), 1e-6, 1e3)
    n_conv = jnp.where((n_conv == iters) & converged(pe, re), i + 1, n_conv)
    return q, r, J, lam, pe, re, n_conv

  r0, J0, pe0, re0 = residual(q0)
  n0 = jnp.where(converged(pe0, re0), 0, iters).astype(jnp.int32)
  lam0 = jnp.full(batch, 1e-2, jnp.float32)
  q, _, _, _, pe, re, n_conv = jax.lax.fori_loop(0, iters, body, (q0, r0, J0, lam0, pe0, re0, n0))
  in_limits = jnp.all((q >= _LOWER) & (q <= _UPPER), -1)
  ok = converged(pe, re) & in_limits & jnp.all(jnp.isfinite(q), -1)
  return IKResult(q=q, pos_err=pe, rot_err=re, ok=ok, iters=n_conv)


def wrist_flip(q):
  """(..., 6) -> the other wrist solution with the same TCP pose: the three wrist axes meet at
  wrist_link's origin, so (roll + pi, -pitch, rotate + pi) gives the same rotation. May leave the
  limits (the wrist pitch range is asymmetric); `ik` projects its seeds."""
  q = jnp.asarray(q)
  return jnp.stack([q[..., 0], q[..., 1], q[..., 2], q[..., 3] + jnp.pi, -q[..., 4],
                    q[..., 5] + jnp.pi], -1)


# Seeds spread over the joint space (waist turned both ways, elbow up and down). With home they lift
# IK's success on random reachable targets (FK of uniform in-limit q) from about 91% (home alone) to
# 99.5%. They are generic in the base frame, so they serve both arms.
EXTRA_SEEDS = ((-2.5, -1.0, 0.8, 0.0, 0.5, 0.0),
               (2.5, -1.0, 0.8, 0.0, 0.5, 0.0),
               (0.0, 0.5, -0.5, 0.0, 0.5, 0.0),
               (0.0, -1.0, 0.8, 0.0, 0.5, 0.0))


def default_seeds(q_current, q_home):
  """(..., 6) current and (6,) or (..., 6) home joint angles -> (..., K, 6) seeds for `ik_multistart`:
  the current q first (continuity), home, the current q's other wrist solution, then EXTRA_SEEDS."""
  q_current = jnp.asarray(q_current, jnp.float32)
  batch = q_current.shape[:-1]
  q_home = jnp.broadcast_to(jnp.asarray(q_home, jnp.float32), batch + (6,))
  extra = jnp.broadcast_to(jnp.asarray(EXTRA_SEEDS, jnp.float32), batch + (len(EXTRA_SEEDS), 6))
  return jnp.concatenate([jnp.stack([q_current, q_home, wrist_flip(q_current)], -2), extra], -2)


def ik_multistart(target_pos, target_rot, q_seeds, T_world_base, **ik_kwargs) -> IKResult:
  """`ik` from each of K seeds; returns the ok solution closest (joint-space L2, unwrapped) to the
  first seed, or, when no seed succeeds, the one with the smallest weighted error (ok=False).

  target_pos: (..., 3). target_rot: (..., 3, 3). q_seeds: (..., K, 6), first = the current q for
  trajectories. T_world_base: (..., 4, 4). kwargs go to `ik`. Returns (...)-shaped IKResult.
  """
  q_seeds = jnp.asarray(q_seeds, jnp.float32)
  res = ik(jnp.asarray(target_pos)[..., None, :], jnp.asarray(target_rot)[..., None, :, :], q_seeds,
           jnp.asarray(T_world_base)[..., None, :, :], **ik_kwargs)
  dist = jnp.linalg.norm(res.q - q_seeds[..., :1, :], axis=-1)
  rot_weight = ik_kwargs.get("rot_weight", ROT_WEIGHT)
  # Failed solutions rank after every success (their score starts at 1e3, beyond any joint distance).
  score = jnp.where(res.ok, dist, 1e3 + res.pos_err + rot_weight * res.rot_err)
  best = jnp.argmin(score, -1)
  k_axis = best.ndim

  def pick(x):  # (..., K) or (..., K, 6) -> (...) or (..., 6)
    idx = best.reshape(best.shape + (1,) * (x.ndim - k_axis))
    return jnp.squeeze(jnp.take_along_axis(x, idx, axis=k_axis), k_axis)

  return IKResult(*map(pick, res))
