"""The simulated Aria glasses: the RGB camera's fisheye image, and the device and camera poses.

Frames (Project Aria conventions, `T_a_b` maps frame b into frame a):
  device   the glasses' frame, which Aria defines as the left SLAM camera's frame;
  rgb      the RGB camera (OpenCV axes: x right, y down, z forward *of the sensor*), at the fixed
           offset T_device_rgb. Aria's RGB sensor is mounted turned by 90 degrees, so its raw image
           is sideways; the pipelines rotate it upright (data_pipelines/aria/undistort.py);
  upright  the upright view of the same camera: x right, y down in the world as the person sees it.
           p_rgb = R_RGB_UPRIGHT @ p_upright (the clockwise-rotated pinhole of undistort.py).

The fisheye image is ray cast directly (no pinhole resampling): every pixel's ray is the
Fisheye624 unprojection of its center (`geometry.fisheye624_unproject`), so the rendered image is
what the calibration says the lens sees; pixels outside the lens's valid image circle are black.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from egomimic_jax import geometry
from egomimic_jax.sim import render

# p_rgb = R @ p_upright; the same rotation as data_pipelines/aria/undistort.R_CAMERA_PINHOLE_CW90.
R_RGB_UPRIGHT = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
_CV_TO_MJ = np.diag([1.0, -1.0, -1.0])  # camera axes: OpenCV (y down, z forward) -> MuJoCo


@dataclasses.dataclass(frozen=True)
class FisheyeRays:
  """Per-pixel rays of a Fisheye624 camera for `render.render(..., rays=...)`.

  rays: (H * W, 2) float32 x, y of MuJoCo-camera-frame rays (x, y, -1), row-major;
  valid: (H, W) bool, inside the valid image circle (and less than 85 degrees off axis).
  """
  height: int
  width: int
  rays: np.ndarray
  valid: np.ndarray


def fisheye_rays(params, width: int, height: int, valid_radius: float | None = None) -> FisheyeRays:
  """Rays of every pixel center of a Fisheye624 camera with `params` (15,) at width x height."""
  params = np.asarray(params, np.float64)
  vv, uu = np.meshgrid(np.arange(height, dtype=np.float64), np.arange(width, dtype=np.float64),
                       indexing="ij")
  uv = np.stack([uu, vv], -1).reshape(-1, 2)
  xy1 = np.asarray(geometry.fisheye624_unproject(jnp.asarray(uv, jnp.float32),
                                                 jnp.asarray(params, jnp.float32)), np.float64)
  angle = np.arctan(np.linalg.norm(xy1[:, :2], axis=-1))
  ok = np.isfinite(xy1).all(-1) & (angle < np.deg2rad(85.0))
  # The unprojection is exact only where the projection is monotonic: keep pixels it maps back.
  back = np.asarray(geometry.fisheye624_project(jnp.asarray(np.where(ok[:, None], xy1, 1.0),
                                                            jnp.float32),
                                                jnp.asarray(params, jnp.float32)))
  ok &= np.linalg.norm(back - uv, axis=-1) < 0.05
  if valid_radius is not None:
    ok &= np.linalg.norm(uv - params[1:3], axis=-1) <= valid_radius
  xy1 = np.where(ok[:, None], xy1, 0.0)
  # OpenCV ray (x, y, 1) -> MuJoCo camera ray (x, -y, -1).
  rays = np.stack([xy1[:, 0], -xy1[:, 1]], -1).astype(np.float32)
  return FisheyeRays(int(height), int(width), rays, ok.reshape(height, width))


def look_at_upright(eye, target, up=(0.0, 0.0, 1.0)):
  """(4, 4) T_world_upright of a camera at `eye` (3,) looking at `target` (3,), horizon level.

  jnp, jit-able. Upright axes: z toward the target, x right (level), y down.
  """
  eye, target = jnp.asarray(eye), jnp.asarray(target)
  z = target - eye
  z = z / jnp.linalg.norm(z)
  x = jnp.cross(z, jnp.asarray(up, z.dtype))
  x = x / jnp.maximum(jnp.linalg.norm(x), 1e-9)
  y = jnp.cross(z, x)
  return geometry.make_T(jnp.stack([x, y, z], -1), eye)


def T_world_rgb_from_upright(T_world_upright):
  """(..., 4, 4) the sideways RGB sensor's pose from its upright view's pose."""
  R = jnp.asarray(R_RGB_UPRIGHT.T, jnp.asarray(T_world_upright).dtype)
  return T_world_upright.at[..., :3, :3].set(T_world_upright[..., :3, :3] @ R)


def mj_camera(T_world_cv, fovy: float = 90.0) -> render.Camera:
  """A renderer camera at the pose of an OpenCV-axes camera frame (4, 4)."""
  R = T_world_cv[:3, :3] @ jnp.asarray(_CV_TO_MJ, T_world_cv.dtype)
  return render.Camera(pos=T_world_cv[:3, 3], mat=R, fovy=jnp.asarray(fovy, jnp.float32))


def pinhole_fovy(focal: float, height: int) -> float:
  """Vertical field of view (degrees) of a pinhole with `focal` px at `height` px."""
  return float(np.rad2deg(2 * np.arctan(height / 2 / focal)))


def render_fisheye(rm: render.RenderModel, fisheye: FisheyeRays, geoms: render.Geoms, T_world_rgb,
                   light=None):
  """The raw (sideways) fisheye RGB frame (H, W, 3) uint8 and its seg (H, W) geom ids (-1 = none,
  also outside the image circle)."""
  rgb, _, seg = render.render(rm, geoms, mj_camera(T_world_rgb), light, rays=fisheye.rays)
  valid = jnp.asarray(fisheye.valid)
  return jnp.where(valid[..., None], rgb, jnp.uint8(0)), jnp.where(valid, seg, -1)
