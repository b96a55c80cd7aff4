"""Kinematic masks and overlay lines of the robot's head frames, as robot_dataset stores them.

  masks/head  (H, W) uint8 0/1   both arms and grippers in the undistorted head image
  line/head   (2, 2, 2) float32  per arm (left, right) the line's endpoints (u, v) px: gripper
                                 keypoint, then elbow keypoint
  line/valid  (2,) bool          both endpoints lie in front of the camera

(the field contract the hand dataset shares; the loader draws them, data/batch_overlay.py).

The head camera frame plays FK's world, as in robot_pose.tcp_in_camera: T_world_base is the
calibration's T_camera_base (2, 4, 4) and T_camera_world the identity, so the masks and lines are
where the calibrated rig puts the arms; a mount that moved against the calibration moves them.

A mask belongs to its head frame, not to a step: the arms are posed by the measured joints at the
frame's capture time (linear interpolation of qpos between the steps around it; exact for simulated
collections, whose frames are captured at steps). Frames shared by several steps are computed once.

One jitted call per episode: `jax.lax.map` over the frames in vmapped blocks (a block's rays x
primitives intermediates stay near 2^20 pixels), the frame count padded to a multiple of
FRAME_PAD so episodes of similar length reuse one compilation. Cost on the 2-core CPU: about
31 ms per 240 x 320 frame, 1.2 ms per 48 x 64 frame (2026-12-14).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from egomimic_jax.data import masking
from egomimic_jax.data.robot_pose import ARM_SLICES
from egomimic_jax.sim import scene

FINGER_INDEX = (6, 13)  # the gripper entries (finger slide, m) of the 14-vector
FRAME_PAD = 64
_BLOCK_PIXELS = 2 ** 20


@functools.lru_cache(maxsize=1)
def arm_geometry() -> masking.ArmGeometry:
  """The ViperX link geoms (both arms share them), read from the simulated rig's MJCF."""
  return masking.arm_geometry(scene.bowl_model(), "left")


def frame_joints(qpos, step_ns, frame_ns) -> np.ndarray:
  """(Nf, 14) float32 joints at frame times frame_ns (Nf,) from qpos (T, 14) at step_ns (T,):
  linear interpolation, clamped to the first and last step."""
  qpos = np.asarray(qpos, np.float64)
  t, f = np.asarray(step_ns, np.float64), np.asarray(frame_ns, np.float64)
  return np.stack([np.interp(f, t, qpos[:, j]) for j in range(qpos.shape[1])], -1).astype(
      np.float32)


def frame_mask_and_line(geom: masking.ArmGeometry, q14, T_camera_base, K, height: int, width: int):
  """One frame: q14 (14,) joints, T_camera_base (2, 4, 4), K (3, 3) -> mask (H, W) uint8 0/1,
  line (2, 2, 2) float32 px, valid (2,) bool (module docstring). jnp, jit-able (size static)."""
  q14 = jnp.asarray(q14, jnp.float32)
  q = jnp.stack([q14[s] for s in ARM_SLICES])  # (2, 6)
  finger = q14[jnp.array(FINGER_INDEX)]  # (2,)
  eye = jnp.eye(4, dtype=jnp.float32)
  mask = masking.robot_mask(geom, q, finger, T_camera_base, eye, K, height, width)
  line, valid = masking.robot_line(q, T_camera_base, eye, K)
  return mask.astype(jnp.uint8), line.astype(jnp.float32), valid


@functools.lru_cache(maxsize=16)
def _episode_fn(height: int, width: int):
  geom = arm_geometry()
  block = max(1, _BLOCK_PIXELS // (height * width))

  def run(q, T_camera_base, K):
    one = lambda q14: frame_mask_and_line(geom, q14, T_camera_base, K, height, width)
    return jax.lax.map(one, q, batch_size=block)

  return jax.jit(run)


def episode_masks(q, T_camera_base, K, height: int, width: int):
  """Masks and lines of an episode's frames in one jitted call.

  q: (Nf, 14) joints per frame (frame_joints); T_camera_base: (2, 4, 4); K: (3, 3) of the
  undistorted head image. Returns numpy masks (Nf, H, W) uint8, lines (Nf, 2, 2, 2) float32,
  valid (Nf, 2) bool.
  """
  q = np.asarray(q, np.float32)
  n = len(q)
  if n == 0:
    return (np.zeros((0, height, width), np.uint8), np.zeros((0, 2, 2, 2), np.float32),
            np.zeros((0, 2), bool))
  padded = -(-n // FRAME_PAD) * FRAME_PAD
  q = np.concatenate([q, np.repeat(q[-1:], padded - n, 0)])
  out = _episode_fn(int(height), int(width))(q, np.asarray(T_camera_base, np.float32),
                                             np.asarray(K, np.float32))
  masks, lines, valid = (np.asarray(x)[:n] for x in out)
  return masks, lines, valid
