"""Rectifying Aria's fisheye RGB images to a pinhole camera (cv2.remap).

EgoMimic trains on Aria RGB undistorted to a 480 x 640 (width x height) pinhole image with focal
length 2 * 133.25430222 ~ 266.5 px and the principal point at the image center ((W - 1) / 2,
(H - 1) / 2), then rotated 90 degrees clockwise to upright (the RGB sensor is mounted sideways). Both
steps are one remap here: the pinhole camera may be rotated about the fisheye camera's optical
center (`R_camera_pinhole`); with the identity it shares the fisheye camera's frame.

For every pinhole pixel: ray = K^-1 (u, v, 1) in the pinhole frame, rotated into the fisheye camera
frame, projected with Fisheye624. Pixels whose ray falls outside the lens's valid image circle or
behind the camera read as black.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from data_pipelines.aria import rotations
from data_pipelines.aria.calibration import CameraCalibration
from egomimic_jax import geometry

EGOMIMIC_FOCAL = 2 * 133.25430222
EGOMIMIC_SIZE = (480, 640)  # (width, height) before the clockwise rotation to upright
# p_camera = R @ p_pinhole for a pinhole image rotated 90 degrees clockwise (np.rot90(image, k=-1)):
# its x axis is the camera's -y and its y axis the camera's x.
R_CAMERA_PINHOLE_CW90 = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
# One compiled program for the whole pixel grid (eager mode would compile every primitive anew).
_fisheye624_project = jax.jit(geometry.fisheye624_project)


@dataclasses.dataclass(frozen=True)
class PinholeCamera:
  """A distortion-free camera sharing the fisheye camera's optical center.

  Attributes:
    width, height: pixels.
    focal: pixels (fx = fy).
    cx, cy: principal point, pixels.
    R_camera_pinhole: (3, 3) pinhole frame -> fisheye camera frame (both OpenCV axes).
  """
  width: int
  height: int
  focal: float
  cx: float
  cy: float
  R_camera_pinhole: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(3))

  @property
  def K(self) -> np.ndarray:
    """(3, 3) intrinsics."""
    return np.array([[self.focal, 0.0, self.cx], [0.0, self.focal, self.cy], [0.0, 0.0, 1.0]])


def pinhole_camera(width: int = EGOMIMIC_SIZE[0], height: int = EGOMIMIC_SIZE[1],
                   focal: float = EGOMIMIC_FOCAL, R_camera_pinhole: np.ndarray | None = None
                   ) -> PinholeCamera:
  """A pinhole camera with the principal point at the image center (EgoMimic's defaults)."""
  return PinholeCamera(int(width), int(height), float(focal), (width - 1) / 2, (height - 1) / 2,
                       np.eye(3) if R_camera_pinhole is None else np.asarray(R_camera_pinhole, float))


def egomimic_upright_pinhole(focal: float = EGOMIMIC_FOCAL) -> PinholeCamera:
  """EgoMimic's rectification including the clockwise turn: a 640 x 480 (width x height) image."""
  return pinhole_camera(EGOMIMIC_SIZE[1], EGOMIMIC_SIZE[0], focal, R_CAMERA_PINHOLE_CW90)


def upright_pinhole(height: int = EGOMIMIC_SIZE[0], width: int = EGOMIMIC_SIZE[1]) -> PinholeCamera:
  """EgoMimic's upright pinhole (480 x 640, height x width) scaled to (height, width): the focal
  length scales with the height (266.5 * height / 480 px), the principal point stays centered, so
  another aspect ratio crops or widens the view sideways."""
  return pinhole_camera(width, height, EGOMIMIC_FOCAL * height / EGOMIMIC_SIZE[0],
                        R_CAMERA_PINHOLE_CW90)


def T_device_pinhole(calib: CameraCalibration, pinhole: PinholeCamera) -> np.ndarray:
  """(4, 4) pinhole frame -> device frame (same origin as the fisheye camera)."""
  return calib.T_device_camera @ rotations.make_T(pinhole.R_camera_pinhole, np.zeros(3))


def build_undistort_map(calib: CameraCalibration,
                        pinhole: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
  """cv2.remap maps from the fisheye image of `calib` to `pinhole`.

  Returns:
    map_x, map_y: (height, width) float32 fisheye pixel coordinates per pinhole pixel; -1 where the
      ray is behind the camera or outside the valid image circle.
  """
  u, v = np.meshgrid(np.arange(pinhole.width, dtype=np.float64),
                     np.arange(pinhole.height, dtype=np.float64))
  rays = np.stack([(u - pinhole.cx) / pinhole.focal, (v - pinhole.cy) / pinhole.focal,
                   np.ones_like(u)], -1)
  rays_cam = rays @ pinhole.R_camera_pinhole.T
  uv = np.asarray(_fisheye624_project(rays_cam, calib.params), np.float64)
  bad = rays_cam[..., 2] <= 1e-6
  # The Fisheye624 polynomial is only calibrated inside the lens's image circle; past it the model
  # can fold back into the image, so rays beyond the circle's edge are masked, not projected.
  if calib.valid_radius is not None:
    bad |= np.linalg.norm(uv - calib.params[1:3], axis=-1) > calib.valid_radius
  w, h = calib.image_size
  bad |= (uv[..., 0] < -0.5) | (uv[..., 0] > w - 0.5) | (uv[..., 1] < -0.5) | (uv[..., 1] > h - 0.5)
  uv[bad] = -1.0
  return uv[..., 0].astype(np.float32), uv[..., 1].astype(np.float32)


def undistort_image(image: np.ndarray, maps: tuple[np.ndarray, np.ndarray],
                    interpolation: int | None = None) -> np.ndarray:
  """(H_f, W_f, C) fisheye image -> (height, width, C) pinhole image (black outside the lens).
  interpolation: an OpenCV flag, default cv2.INTER_LINEAR."""
  import cv2  # here, not at the top: modules that only read recordings' CSVs need no OpenCV

  if interpolation is None:
    interpolation = cv2.INTER_LINEAR
  return cv2.remap(image, maps[0], maps[1], interpolation, borderMode=cv2.BORDER_CONSTANT,
                   borderValue=0)
