"""Where the two ViperX TCPs are in the head-camera frame, from the 14-vector joint layout.

Both the robot's proprioception (measured qpos) and its pose actions (commanded /action) are this
function of a joint vector; keeping one definition keeps the two in the same frame.
14-vector layout (ALOHA): per arm (left, then right) 6 joints (rad) and 1 gripper value.
"""

from __future__ import annotations

import numpy as np

from egomimic_jax.robots import viperx

ARM_SLICES = (slice(0, 6), slice(7, 13))  # the 6 arm joints of left, right in the 14-vector


def tcp_in_camera(q14, T_camera_base) -> np.ndarray:
  """TCP positions of both arms in the head-camera frame.

  Args:
    q14: (..., 14) joint vectors (rad; grippers ignored).
    T_camera_base: (2, 4, 4) base_link -> camera, or (..., 2, 4, 4) for a camera that moves against
      the bases (broadcasts against q14's leading axes).
  Returns:
    (..., 2, 3) float32, left and right TCP (m, OpenCV camera axes).
  """
  q14 = np.asarray(q14, np.float32)
  T = np.asarray(T_camera_base, np.float64)
  # The camera plays FK's world (T_world_base = T_camera_base): its output is then camera-frame.
  return np.stack([np.asarray(viperx.fk(q14[..., s], T[..., a, :, :].astype(np.float32)).tcp_pos)
                   for a, s in enumerate(ARM_SLICES)], -2)
