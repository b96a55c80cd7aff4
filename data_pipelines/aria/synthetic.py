"""Small synthetic recordings (format tests, smoke runs) and a real Aria RGB calibration.

`aria_rgb_calibration` is the camera-rgb calibration of a real Aria device (Project Aria MPS sample,
online calibration v1.1.0, 1408 x 1408): a realistic default for a simulated head camera.
The trajectory and hand tracks here are smooth or random numbers with valid structure (unit
quaternions, strictly increasing times, missing hands), not human motion.
"""

from __future__ import annotations

import numpy as np

from data_pipelines.aria import rotations
from data_pipelines.aria.calibration import FISHEYE624, RGB, CameraCalibration
from data_pipelines.aria.hand_tracking_results import HandTrackingResults
from data_pipelines.aria.trajectory import Trajectory, trajectory_from_poses
from data_pipelines.aria.wrist_and_palm import WristAndPalmPoses

ARIA_RGB_PARAMS_1408 = np.array([
    609.0993041992188, 714.49365234375, 705.4052124023438, 0.4153491258621216, -0.46660879254341125,
    0.0394107960164547, 1.304983139038086, -1.7682749032974243, 0.6525987982749939,
    7.804521010257304e-05, 0.0006019965512678027, -0.0011151430662721395, 0.0006172532448545098,
    -0.00233874237164855, 0.0016606695717200637])
ARIA_T_DEVICE_RGB = rotations.make_T(
    rotations.quat_xyzw_to_mat([0.3335689602188102, 0.0339853373462576, 0.042336946607313145,
                                0.9411611597255661]),
    [-0.004422292398892606, -0.013187762247850052, -0.0038855180005876594])


def aria_rgb_calibration(size: int = 1408) -> CameraCalibration:
  """camera-rgb of a real Aria at (size, size) pixels (rescaled from 1408)."""
  cam = CameraCalibration(label=RGB, model=FISHEYE624, params=ARIA_RGB_PARAMS_1408.copy(),
                          T_device_camera=ARIA_T_DEVICE_RGB.copy(), image_size=(1408, 1408),
                          serial_number="0450577b730401974401100000000000",
                          valid_radius=1415 * 1408 / 2880)
  return cam if size == 1408 else cam.rescaled(size, size)


def head_trajectory(t0_us: int = 5_000_000, seconds: float = 2.0,
                    rate_hz: float = 1000.0) -> Trajectory:
  """A smooth closed-loop head trajectory: walking along world x at 0.3 m/s, yawing and pitching."""
  t = t0_us + np.round(np.arange(int(seconds * rate_hz)) * 1e6 / rate_hz).astype(np.int64)
  s = (t - t0_us) * 1e-6
  yaw, pitch = 0.4 * np.sin(2 * s), 0.2 * np.sin(3 * s + 1)
  zero = np.zeros_like(s)
  R = (rotations.quat_xyzw_to_mat(np.stack([zero, zero, np.sin(yaw / 2), np.cos(yaw / 2)], -1))
       @ rotations.quat_xyzw_to_mat(np.stack([np.sin(pitch / 2), zero, zero, np.cos(pitch / 2)], -1)))
  p = np.stack([0.3 * s, 0.1 * np.sin(s), 1.6 + 0.02 * np.cos(4 * s)], -1)
  return trajectory_from_poses(t, rotations.make_T(R, p), utc_start_ns=1_700_000_000_000_000_000,
                               quality_score=np.linspace(0.5, 1.0, len(t)))


def hand_tracks(t0_us: int = 5_000_000, n: int = 60, rate_hz: float = 30.0, missing: float = 0.2,
                seed: int = 0) -> tuple[WristAndPalmPoses, HandTrackingResults]:
  """Random v2 hand files for both hands, each hand missing in a `missing` fraction of frames."""
  rng = np.random.default_rng(seed)
  t = t0_us + np.round(np.arange(n) * 1e6 / rate_hz).astype(np.int64)
  conf = rng.uniform(0.5, 1.0, (n, 2))
  conf[rng.random((n, 2)) < missing] = -1.0
  wrist = rng.normal([0.1, 0.3, 0.3], 0.05, (n, 2, 3))
  palm = wrist + [0.0, 0.0, 0.05]
  normals = rng.normal(size=(2, n, 2, 3))
  normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
  poses = WristAndPalmPoses(t, conf, wrist, palm, normals[0], normals[1])
  landmarks = wrist[:, :, None] + rng.normal(0, 0.04, (n, 2, 21, 3))
  landmarks[:, :, 5] = wrist
  T = rotations.make_T(rotations.quat_xyzw_to_mat(rng.normal(size=(n, 2, 4))), wrist)
  return poses, HandTrackingResults(t, conf, landmarks, T, normals[0], normals[1])
