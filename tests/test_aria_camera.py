"""Fisheye624 projection/unprojection and fisheye -> pinhole rectification."""

import os
import pathlib

import jax
import numpy as np
import pytest

from data_pipelines import aria
from data_pipelines.aria import undistort
from data_pipelines.aria.synthetic import aria_rgb_calibration
from egomimic_jax import geometry

FIXTURES = pathlib.Path(os.environ.get(
    "EGOMIMIC_ARIA_FIXTURES",
    pathlib.Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "aria_mps_sample"))
project = jax.jit(geometry.fisheye624_project)
unproject = jax.jit(geometry.fisheye624_unproject)


def image_grid(cam, n=41):
  """(n * n, 2) grid over the image and (n * n,) bool: inside the valid image circle.

  Same shapes for every camera, so the jitted functions compile once.
  """
  w, h = cam.image_size
  u, v = np.meshgrid(np.linspace(0, w - 1, n), np.linspace(0, h - 1, n))
  uv = np.stack([u, v], -1).reshape(-1, 2)
  return uv, np.linalg.norm(uv - cam.params[1:3], axis=-1) < cam.valid_radius


def fixture_cameras():
  if not FIXTURES.is_dir():
    pytest.skip(f"Aria MPS sample files not found at {FIXTURES}")
  old = aria.read_online_calibration(FIXTURES / "trajectory" / "online_calibration.jsonl")
  new = aria.read_online_calibration(FIXTURES / "trajectory" / "online_calibration_v1_1_0.jsonl")
  return [old.cameras[0][aria.RGB], new.cameras[0][aria.RGB], new.cameras[0]["camera-slam-left"]]


@pytest.mark.parametrize("which", [0, 1, 2])
def test_project_unproject_round_trip_on_fixture_calibration(which):
  cam = fixture_cameras()[which]
  uv, inside = image_grid(cam)
  rays = np.asarray(unproject(uv, cam.params))
  np.testing.assert_allclose(rays[inside, 2], 1.0)
  back = np.asarray(project(rays, cam.params))
  np.testing.assert_allclose(back[inside], uv[inside], atol=1e-3)


def test_unproject_project_round_trip_and_center():
  cam = aria_rgb_calibration()
  rng = np.random.default_rng(0)
  p = rng.normal(0, 0.4, (500, 3)) + [0, 0, 1.0]
  p = p[(p[:, 2] > 0.1) & (np.linalg.norm(p[:, :2], axis=-1) < np.tan(np.radians(50)) * p[:, 2])]
  uv = np.asarray(project(p, cam.params))
  rays = np.asarray(unproject(uv, cam.params))
  np.testing.assert_allclose(rays, p / p[:, 2:], atol=2e-5)
  # The optical axis hits the principal point; the model ignores the depth along a ray.
  np.testing.assert_allclose(np.asarray(project(np.array([0, 0, 2.0]), cam.params)), cam.params[1:3],
                             atol=1e-4)
  np.testing.assert_allclose(np.asarray(project(3 * p, cam.params)), uv, atol=1e-3)


def test_two_focal_lengths_variant_matches_single():
  cam = aria_rgb_calibration()
  p16 = np.concatenate([cam.params[:1], cam.params])
  pts = np.array([[0.1, -0.2, 1.0], [0.4, 0.3, 0.8]])
  np.testing.assert_allclose(np.asarray(project(pts, p16)), np.asarray(project(pts, cam.params)),
                             atol=1e-4)


def test_project_matches_the_documented_model_in_float64():
  # The Fisheye624 formula written out once more with numpy in float64, term by term.
  cam = aria_rgb_calibration()
  f, cx, cy, *k = cam.params[:9]
  p0, p1, s0, s1, s2, s3 = cam.params[9:]
  x, y, z = 0.3, -0.2, 1.1
  a, b = x / z, y / z
  r = np.hypot(a, b)
  th = np.arctan(r)
  thd = th * (1 + sum(k[i] * th ** (2 * i + 2) for i in range(6)))
  xr, yr = thd * a / r, thd * b / r
  rd2 = xr * xr + yr * yr
  ud = xr + (2 * xr * xr + rd2) * p0 + 2 * xr * yr * p1 + s0 * rd2 + s1 * rd2 ** 2
  vd = yr + (2 * yr * yr + rd2) * p1 + 2 * xr * yr * p0 + s2 * rd2 + s3 * rd2 ** 2
  np.testing.assert_allclose(np.asarray(project(np.array([x, y, z]), cam.params)),
                             [f * ud + cx, f * vd + cy], atol=1e-3)


def dot_image(size, center, sigma=2.5):
  yy, xx = np.mgrid[:size[1], :size[0]]
  return np.exp(-((xx - center[0]) ** 2 + (yy - center[1]) ** 2) / (2 * sigma ** 2)).astype(np.float32)


def centroid(img):
  w = np.where(img > 0.3 * img.max(), img, 0)
  yy, xx = np.mgrid[:img.shape[0], :img.shape[1]]
  return np.array([(w * xx).sum() / w.sum(), (w * yy).sum() / w.sum()])


@pytest.mark.parametrize("upright", [False, True])
def test_point_projects_consistently_through_fisheye_and_pinhole(upright):
  cam = aria_rgb_calibration(704)
  pin = (undistort.egomimic_upright_pinhole(focal=undistort.EGOMIMIC_FOCAL / 2) if upright
         else undistort.pinhole_camera(240, 320, undistort.EGOMIMIC_FOCAL / 2))
  maps = undistort.build_undistort_map(cam, pin)
  T_device_pin = undistort.T_device_pinhole(cam, pin)
  for p_device in ([0.05, -0.08, 0.5], [-0.1, 0.05, 0.4]):
    p_cam = (np.linalg.inv(cam.T_device_camera) @ np.r_[p_device, 1])[:3]
    fisheye_uv = np.asarray(project(p_cam, cam.params))
    out = undistort.undistort_image(dot_image(cam.image_size, fisheye_uv), maps)
    p_pin = (np.linalg.inv(T_device_pin) @ np.r_[p_device, 1])[:3]
    expected = (pin.K @ p_pin)[:2] / p_pin[2]
    np.testing.assert_allclose(centroid(out), expected, atol=0.3)


def test_upright_rectification_is_the_rotated_image():
  cam = aria_rgb_calibration(352)
  rng = np.random.default_rng(0)
  img = rng.integers(0, 256, (352, 352, 3), dtype=np.uint8)
  side = undistort.undistort_image(img, undistort.build_undistort_map(
      cam, undistort.pinhole_camera(120, 160, undistort.EGOMIMIC_FOCAL / 4)))
  up = undistort.undistort_image(img, undistort.build_undistort_map(
      cam, undistort.pinhole_camera(160, 120, undistort.EGOMIMIC_FOCAL / 4,
                                    undistort.R_CAMERA_PINHOLE_CW90)))
  assert side.shape == (160, 120, 3) and up.shape == (120, 160, 3)
  np.testing.assert_array_equal(up, np.rot90(side, k=-1))


def test_default_rectification_and_masking():
  cam = aria_rgb_calibration()
  pin = undistort.pinhole_camera()
  assert (pin.width, pin.height) == (480, 640)
  assert pin.focal == pytest.approx(266.5, abs=0.01) and (pin.cx, pin.cy) == (239.5, 319.5)
  mx, my = undistort.build_undistort_map(cam, pin)
  assert mx.shape == (640, 480) and mx.dtype == np.float32
  # The center maps near the fisheye principal point; a very wide pinhole's corners leave the lens.
  np.testing.assert_allclose([mx[319, 239], my[319, 239]], cam.params[1:3], atol=2.5)
  wide = undistort.build_undistort_map(cam, undistort.pinhole_camera(480, 640, 80.0))
  assert wide[0][0, 0] == -1 and wide[0][320, 240] > 0
  img = np.full((1408, 1408, 3), 200, np.uint8)
  out = undistort.undistort_image(img, wide)
  assert out[0, 0].tolist() == [0, 0, 0] and out[320, 240].tolist() == [200, 200, 200]
