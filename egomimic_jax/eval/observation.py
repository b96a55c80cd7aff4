"""What a policy sees in the simulated lab, made inside jit the way its training data was made.

Per environment (vmap for batches), for one PolicySpec:
  images/head         (H, W, 3) uint8  cam_high rendered at the spec's head_hw (an undistorted
                                       pinhole, as the robot dataset stores it), then the spec's
                                       visual mode: the kinematic arm mask black and/or the red
                                       line per arm, from the measured joints, the rig's nominal
                                       calibration T_camera_base and this image's K, the same
                                       functions data_pipelines/robot_masks.py builds the dataset's
                                       masks and lines with
  images/left_wrist, right_wrist (h, w, 3) uint8 when the spec has wrist cameras
  proprio             (20,) float32    14 measured joints + left and right TCP xyz (m) in the head
                                       camera frame through T_camera_base (reader.robot_proprio)

The calibration is the nominal rig's (sim/cameras.rig_calibration), as collections write it: an
episode's few-mm mount perturbation is not in it, in evaluation as in the training data.
"""

from __future__ import annotations

import functools

import jax.numpy as jnp
import numpy as np

from egomimic_jax.data import masking
from egomimic_jax.data.robot_pose import ARM_SLICES
from egomimic_jax.robots import viperx
from egomimic_jax.sim import cameras, scene
from egomimic_jax.sim import env as env_lib
from egomimic_jax.eval import policies

FINGER_INDEX = (6, 13)  # the gripper entries (finger slide, m) of the 14-vector


@functools.lru_cache(maxsize=1)
def arm_geometry() -> masking.ArmGeometry:
  """The ViperX link geoms of the simulated rig (both arms share them)."""
  return masking.arm_geometry(scene.bowl_model(), "left")


def calibration(env: env_lib.BowlEnv, head_hw) -> tuple[np.ndarray, np.ndarray]:
  """-> T_camera_base (2, 4, 4) float32 (left, right), K (3, 3) float32 of the head camera at
  head_hw (H, W): the rig's nominal calibration."""
  cal = cameras.rig_calibration(env.mj_model, tuple(head_hw))
  T = np.stack([np.asarray(cal[f"T_camera_base_{a}"]) for a in scene.ARMS]).astype(np.float32)
  return T, np.asarray(cal["head_camera"]["K"], np.float32)


def tcp_in_camera(q14, T_camera_base):
  """(14,) joints -> (2, 3) left and right TCP (m) in the head-camera frame (jnp; robot_pose's)."""
  return jnp.stack([viperx.fk(q14[s], T_camera_base[a]).tcp_pos for a, s in enumerate(ARM_SLICES)])


def proprio(q14, T_camera_base):
  """(14,) measured joints -> (20,) unnormalized proprioception (schema.ROBOT_PROPRIO)."""
  return jnp.concatenate([q14, tcp_in_camera(q14, T_camera_base).reshape(6)])


def overlay(image, q14, T_camera_base, K, mode: str):
  """(H, W, 3) uint8 head image -> the same with `mode` (masking.VISUAL_MODES) drawn: the arms'
  kinematic mask and the gripper-to-elbow line of each arm in front of the camera."""
  draw_mask, draw_line = masking.VISUAL_MODES[mode]
  if not (draw_mask or draw_line):
    return image
  H, W = image.shape[:2]
  q = jnp.stack([q14[s] for s in ARM_SLICES])  # (2, 6)
  eye = jnp.eye(4, dtype=jnp.float32)
  mask = (masking.robot_mask(arm_geometry(), q, q14[jnp.array(FINGER_INDEX)], T_camera_base, eye,
                             K, H, W) if draw_mask else jnp.zeros((H, W), bool))
  line, valid = masking.robot_line(q, T_camera_base, eye, K)
  return masking.overlay_mode(image, mask, line, masking.line_thickness(H, W), valid, mode)


class Sensors:
  """The observation function of one spec in one env (static: cameras, calibration)."""

  def __init__(self, env: env_lib.BowlEnv, spec: policies.PolicySpec):
    self.env, self.spec = env, spec
    self.rig = None
    if spec.head_hw is not None:
      self.rig = cameras.CameraRig.build(env.mj_model, spec.head_hw, spec.wrist_hw or (8, 8))
      T, K = calibration(env, spec.head_hw)
    else:
      T, K = calibration(env, (240, 320))  # proprio needs the extrinsics only
    self.T_camera_base, self.K = jnp.asarray(T), jnp.asarray(K)

  def __call__(self, state: env_lib.EnvState) -> dict:
    """One environment's observation (module docstring); t and episode are added by the rollout."""
    q14 = self.env.observe(state)["qpos"]
    obs = {"proprio": proprio(q14, self.T_camera_base)}
    if self.rig is not None:
      rgb, _, _ = self.rig.render_head(state)
      images = {"head": overlay(rgb, q14, self.T_camera_base, self.K, self.spec.visual_mode)}
      if self.spec.wrist_hw is not None:
        wrists, _, _ = self.rig.render_wrists(state)
        images.update(left_wrist=wrists[0], right_wrist=wrists[1])
      obs["images"] = images
    return obs
