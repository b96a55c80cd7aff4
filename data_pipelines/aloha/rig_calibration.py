"""The robot rig's calibration file, `calibration.json` beside the episodes of a collection.

  {"head_camera": {"model": "pinhole", "height": H, "width": W,
                   "K": 3 x 3 (px, OpenCV), "distortion": [k1, k2, p1, p2, k3] (OpenCV),
                   "frame": "OpenCV (x right, y down, z forward)", ...},
   "T_camera_base_left": 4 x 4, "T_camera_base_right": 4 x 4}

T_camera_base_<arm> maps points in the arm's base_link frame (m) to the head camera's frame (OpenCV
axes, m): the hand-eye calibration of a rig whose head camera is fixed to the robot. It is nominal
(a lab's calibration, not the per-episode mount perturbation of the simulator).
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib

import numpy as np

from data_pipelines.errors import RecordingError

ARMS = ("left", "right")
# OpenCV accepts 4, 5, 8, 12 or 14 distortion coefficients.
DISTORTION_LENGTHS = (4, 5, 8, 12, 14)


@dataclasses.dataclass(frozen=True)
class RigCalibration:
  """Head-camera intrinsics and the arms' bases in the head-camera frame.

  Attributes:
    K: (3, 3) float64 pinhole intrinsics (px) for `height` x `width` images.
    distortion: (n,) float64 OpenCV coefficients; all zero for an undistorted camera.
    T_camera_base: (2, 4, 4) float64, arms in ARMS order, base_link -> head camera (OpenCV axes, m).
  """
  path: pathlib.Path
  K: np.ndarray
  distortion: np.ndarray
  height: int
  width: int
  T_camera_base: np.ndarray

  @property
  def undistorted(self) -> bool:
    return not np.any(self.distortion)


def _array(path, field, value, shape) -> np.ndarray:
  try:
    a = np.asarray(value, np.float64)
  except (TypeError, ValueError):
    a = None
  if a is None or a.shape != shape or not np.all(np.isfinite(a)):
    found = "non-numeric entries" if a is None else (
        f"shape {a.shape}" if a.shape != shape else "non-finite entries")
    raise RecordingError(path, field, f"a finite {' x '.join(map(str, shape))} array of numbers",
                         found)
  return a


def _rigid(path, field, value) -> np.ndarray:
  T = _array(path, field, value, (4, 4))
  R = T[:3, :3]
  if not np.allclose(T[3], [0, 0, 0, 1]) or not np.allclose(R @ R.T, np.eye(3), atol=1e-4) \
      or np.linalg.det(R) < 0:
    raise RecordingError(path, field, "a rigid transform (orthonormal rotation, det +1, last row "
                         "0 0 0 1)", f"{T.round(4).tolist()}")
  return T


def read_rig_calibration(path: str | os.PathLike) -> RigCalibration:
  """Reads and validates `calibration.json`.

  Raises:
    RecordingError: missing or unparsable file, a missing key, a camera model other than pinhole,
      malformed intrinsics, or a T_camera_base that is not a rigid transform.
  """
  path = pathlib.Path(path)
  try:
    obj = json.loads(path.read_text())
  except FileNotFoundError:
    raise RecordingError(path, "file", "the rig calibration (calibration.json) of the collection")
  except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
    raise RecordingError(path, "file", "a JSON object", f"unparsable ({e})") from None
  if not isinstance(obj, dict):
    raise RecordingError(path, "file", "a JSON object", type(obj).__name__)

  def get(d, key, where):
    if not isinstance(d, dict) or key not in d:
      have = sorted(d) if isinstance(d, dict) else type(d).__name__
      raise RecordingError(path, where, "a key of that name", f"keys {have}")
    return d[key]

  cam = get(obj, "head_camera", "head_camera")
  model = get(cam, "model", "head_camera.model")
  if model != "pinhole":
    raise RecordingError(path, "head_camera.model", "'pinhole' (OpenCV pinhole + distortion)",
                         repr(model))
  K = _array(path, "head_camera.K", get(cam, "K", "head_camera.K"), (3, 3))
  if not (K[0, 0] > 0 and K[1, 1] > 0 and np.allclose(K[2], [0, 0, 1])
          and K[1, 0] == 0 and K[2, 0] == 0):
    raise RecordingError(path, "head_camera.K", "[[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, "
                         "fy > 0", f"{K.tolist()}")
  try:
    dist = np.asarray(cam.get("distortion", [0.0] * 5), np.float64)
  except (TypeError, ValueError):
    dist = np.full(1, np.nan)  # refused just below, with the file's own value quoted
  if dist.ndim != 1 or len(dist) not in DISTORTION_LENGTHS or not np.all(np.isfinite(dist)):
    raise RecordingError(path, "head_camera.distortion",
                         f"a list of {', '.join(map(str, DISTORTION_LENGTHS))} finite numbers",
                         repr(cam.get("distortion")))
  hw = []
  for key in ("height", "width"):
    v = get(cam, key, f"head_camera.{key}")
    if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
      raise RecordingError(path, f"head_camera.{key}", "a positive integer (pixels)", repr(v))
    hw.append(v)
  T = np.stack([_rigid(path, f"T_camera_base_{arm}", get(obj, f"T_camera_base_{arm}",
                                                         f"T_camera_base_{arm}"))
                for arm in ARMS])
  return RigCalibration(path=path, K=K, distortion=dist, height=hw[0], width=hw[1], T_camera_base=T)
