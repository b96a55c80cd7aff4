"""ViperX 300 S forward kinematics (JAX), and the arm's base pose read from a MuJoCo model or data.

The constants are the public kinematics, identical to assets/viperx300s.xml (tests check that): each
link's origin is offset from its parent's by `LINK_OFFSETS[i]` in the parent's frame, then rotated by
joint i about `JOINT_AXES[i]` (the link's own frame; every body quaternion in the XML is identity).

Frames: `T_world_base` is the pose of the arm's `base_link` in the world. The rig mounts both arms
inverted, so base z points down; FK itself does not care. The TCP frame is the gripper_link frame
moved to the point between the finger pads: x = approach axis (out of the gripper), y = the axis the
fingers close along, z = x cross y.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import mujoco
import numpy as np

from egomimic_jax import geometry

JOINT_NAMES = ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate")
LINK_NAMES = ("shoulder_link", "upper_arm_link", "upper_forearm_link", "lower_forearm_link",
              "wrist_link", "gripper_link")
NUM_JOINTS = 6

# (6, 3) origin of link i in its parent's frame (base_link for the shoulder).
LINK_OFFSETS = np.array([
    [0.0, 0.0, 0.079],
    [0.0, 0.0, 0.04805],
    [0.05955, 0.0, 0.3],
    [0.2, 0.0, 0.0],
    [0.1, 0.0, 0.0],
    [0.069744, 0.0, 0.0],
])
# (6, 3) joint i's axis in link i's frame.
JOINT_AXES = np.array([
    [0.0, 0.0, 1.0],
    [0.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [1.0, 0.0, 0.0],
])
# (6,) joint limits (rad). The three roll joints stop just short of +-pi.
JOINT_LOWER = np.array([-3.14158, -1.85005, -1.76278, -3.14158, -1.8675, -3.14158])
JOINT_UPPER = np.array([3.14158, 1.25664, 1.6057, 3.14158, 2.23402, 3.14158])
# (6,) joints whose range spans a full turn: an angle off by 2 pi is the same pose.
JOINT_WRAPS = np.array([True, False, False, True, False, True])

# Each finger slides along +-y of gripper_link, this far from the center (m): closed .. open.
FINGER_RANGE = (0.021, 0.057)

# Points in link frames. Keypoints mark the arm for masks and overlay lines; the TCP is the point
# between the finger pads.
TCP_OFFSET = np.array([0.1, 0.0, 0.0])  # in gripper_link
KEYPOINT_NAMES = ("elbow_kp", "forearm_kp", "wrist_kp", "gripper_kp")
KEYPOINT_LINKS = (2, 3, 4, 5)  # index into LINK_NAMES
KEYPOINT_OFFSETS = np.array([
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0],
    [0.045, 0.0, 0.0],
])


class FK(NamedTuple):
  """Forward kinematics of one arm (or a batch `...`), everything in the world frame.

  tcp_pos: (..., 3). tcp_rot: (..., 3, 3), columns = approach, closing, normal axes.
  link_T: (..., 6, 4, 4) poses T_world_link of LINK_NAMES. keypoints: (..., 4, 3) KEYPOINT_NAMES.
  """
  tcp_pos: jnp.ndarray
  tcp_rot: jnp.ndarray
  link_T: jnp.ndarray
  keypoints: jnp.ndarray


def joint_transforms(q):
  """(..., 6) joint angles -> (..., 6, 4, 4) T_parent_link of each link."""
  q = jnp.asarray(q)
  R = geometry.axis_angle_to_mat(jnp.asarray(JOINT_AXES, q.dtype), q)
  offsets = jnp.broadcast_to(jnp.asarray(LINK_OFFSETS, q.dtype), q.shape + (3,))
  return geometry.make_T(R, offsets)


def fk(q, T_world_base) -> FK:
  """Forward kinematics. q: (..., 6) rad; T_world_base: (..., 4, 4) (broadcasts against q)."""
  q = jnp.asarray(q)
  T = jnp.asarray(T_world_base, q.dtype)
  local = joint_transforms(q)
  links = []
  for i in range(NUM_JOINTS):  # a static chain of six: unrolled under jit
    T = T @ local[..., i, :, :]
    links.append(T)
  link_T = jnp.stack(links, -3)
  kp = jnp.stack([geometry.apply_T(link_T[..., li, :, :], jnp.asarray(off, q.dtype))
                  for li, off in zip(KEYPOINT_LINKS, KEYPOINT_OFFSETS)], -2)
  T_g = link_T[..., 5, :, :]
  return FK(tcp_pos=geometry.apply_T(T_g, jnp.asarray(TCP_OFFSET, q.dtype)),
            tcp_rot=T_g[..., :3, :3], link_T=link_T, keypoints=kp)


def jacobian(q, T_world_base):
  """Geometric Jacobian of the TCP, (..., 6, 6): rows = linear (m/s) then angular (rad/s) velocity
  in the world frame, per unit joint rate. Returns (J, the FK it was built from).

  Analytic (each joint's world axis and origin), so it costs one FK instead of jacfwd's six.
  """
  out = fk(q, T_world_base)
  local_axes = jnp.asarray(JOINT_AXES, out.tcp_pos.dtype)
  axes = jnp.einsum("...kij,kj->...ki", out.link_T[..., :3, :3], local_axes)  # (..., 6, 3) world
  origins = out.link_T[..., :3, 3]
  lin = jnp.cross(axes, out.tcp_pos[..., None, :] - origins)
  return jnp.swapaxes(jnp.concatenate([lin, axes], -1), -1, -2), out


def base_body_name(arm: str) -> str:
  return f"{arm}/base_link"


def base_body_id(m: mujoco.MjModel, arm: str) -> int:
  i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, base_body_name(arm))
  if i < 0:
    raise ValueError(f"MjModel has no body '{base_body_name(arm)}': expected an arm named '{arm}'")
  return i


def T_world_base_from_model(m: mujoco.MjModel, arm: str) -> np.ndarray:
  """(4, 4) pose of `arm`'s base_link in the world, from the model's mount (qpos0; the base sits
  above every joint of the arm, so any qpos gives the same pose)."""
  d = mujoco.MjData(m)
  mujoco.mj_kinematics(m, d)
  i = base_body_id(m, arm)
  T = np.eye(4)
  T[:3, :3] = d.xmat[i].reshape(3, 3)
  T[:3, 3] = d.xpos[i]
  return T


def T_world_base_from_data(d, body_id: int):
  """(..., 4, 4) pose of body `body_id` (see `base_body_id`) from MuJoCo or MJX data after
  kinematics; `d.xpos` (..., nbody, 3) and `d.xmat` (..., nbody, 3, 3) or (..., nbody, 9)."""
  pos = jnp.asarray(d.xpos)[..., body_id, :]
  xmat = jnp.asarray(d.xmat)
  if xmat.shape[-1] == 9:  # MjData stores row-major flat matrices
    xmat = xmat.reshape(xmat.shape[:-1] + (3, 3))
  return geometry.make_T(xmat[..., body_id, :, :], pos)
