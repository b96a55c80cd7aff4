"""Camera calibrations: MPS slam/online_calibration.jsonl and device-calibration JSON files.

Both hold a "CameraCalibrations" list of per-camera objects (the Project Aria calibration JSON):
  Label                    "camera-rgb", "camera-slam-left", "camera-slam-right", ...
  Projection.Name          "FisheyeRadTanThinPrism" (Fisheye624)
  Projection.Params        15 floats: f, cx, cy, k0..k5, p0, p1, s0..s3 (pixels of the image size)
  T_Device_Camera          {"Translation": [x, y, z] (m), "UnitQuaternion": [w, [x, y, z]]}
  SerialNumber, Calibrated, TimeOffsetSec_Device_Camera (optional, s)
online_calibration.jsonl has one such record per line (about every 100 ms) with
tracking_timestamp_us and utc_timestamp_ns; from MPS SLAM v1.1.0 on a record also has
"ImageSizes" ([width, height] per camera, same order) and "ReadoutTimesSec" ([[camera index, s]]).
Without ImageSizes the parameters are for the full sensor: camera-rgb 2880x2880, SLAM and
eye-tracking cameras 640x480 (what projectaria_tools assumes). Records written before June 2023 hold
the calibration lists as Python-literal strings; those are parsed too.
A device-calibration JSON (the factory calibration of a recording without VRS) is one JSON object
with the same "CameraCalibrations" list; this project also writes "ImageSizes" there.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
from typing import Sequence

import numpy as np

from data_pipelines.aria import rotations
from egomimic_jax.atomic_file import write_text_atomic
from data_pipelines.aria.errors import RecordingError

RGB = "camera-rgb"
FISHEYE624 = "FisheyeRadTanThinPrism"
FULL_SENSOR_SIZE = {RGB: (2880, 2880), "camera-slam-left": (640, 480),
                    "camera-slam-right": (640, 480), "camera-et-left": (640, 480),
                    "camera-et-right": (640, 480)}
# Radius of the lens's image circle at full resolution, pixels (projectaria_tools' values).
FULL_SENSOR_VALID_RADIUS = {RGB: 1415.0, "camera-slam-left": 330.0, "camera-slam-right": 330.0}


@dataclasses.dataclass(frozen=True)
class CameraCalibration:
  """One camera's intrinsics and extrinsics.

  Attributes:
    label: Aria camera label ("camera-rgb").
    model: projection model name ("FisheyeRadTanThinPrism").
    params: (15,) float64 f, cx, cy (pixels), k0..k5, p0, p1, s0..s3, for images of `image_size`.
    T_device_camera: (4, 4) camera frame (OpenCV axes: x right, y down, z forward) -> device frame.
    image_size: (width, height) pixels.
    serial_number: camera serial.
    time_offset_s: TimeOffsetSec_Device_Camera (capture time correction; 0 when absent).
    readout_time_s: rolling-shutter readout time, or None.
    valid_radius: radius of the valid image circle around the principal point, pixels, or None.
  """
  label: str
  model: str
  params: np.ndarray
  T_device_camera: np.ndarray
  image_size: tuple[int, int]
  serial_number: str = ""
  time_offset_s: float = 0.0
  readout_time_s: float | None = None
  valid_radius: float | None = None

  def rescaled(self, width: int, height: int) -> "CameraCalibration":
    """The same camera for images resized to (width, height) (isotropic scaling only).

    Focal length scales by s; the principal point maps as c' = s (c + 0.5) - 0.5 (pixel centers at
    integers); distortion coefficients are dimensionless and stay.
    """
    w0, h0 = self.image_size
    s = width / w0
    if abs(height / h0 - s) > 1e-6:
      raise ValueError(f"{self.label}: {w0}x{h0} -> {width}x{height} is not an isotropic scaling")
    p = np.array(self.params, np.float64)
    p[0] *= s
    p[1:3] = s * (p[1:3] + 0.5) - 0.5
    return dataclasses.replace(
        self, params=p, image_size=(int(width), int(height)),
        valid_radius=None if self.valid_radius is None else self.valid_radius * s)


@dataclasses.dataclass(frozen=True)
class OnlineCalibrations:
  """online_calibration.jsonl: M records in file order.

  Attributes:
    tracking_timestamp_us: (M,) int64 device clock.
    utc_timestamp_ns: (M,) int64, -1 where unavailable.
    cameras: M dicts label -> CameraCalibration.
  """
  tracking_timestamp_us: np.ndarray
  utc_timestamp_ns: np.ndarray
  cameras: tuple[dict[str, CameraCalibration], ...]

  def __len__(self) -> int:
    return len(self.cameras)

  def nearest(self, label: str, tracking_timestamp_us: int) -> CameraCalibration:
    """The record of `label` closest in time to `tracking_timestamp_us`."""
    k = int(np.argmin(np.abs(self.tracking_timestamp_us - int(tracking_timestamp_us))))
    return self.cameras[k][label]


def parse_camera(path, where: str, cam: dict, image_size=None,
                 readout_time_s=None) -> CameraCalibration:
  """One "CameraCalibrations" entry -> CameraCalibration (`where` names it in errors)."""
  try:
    label = str(cam["Label"])
    model = str(cam["Projection"]["Name"])
    params = np.asarray(cam["Projection"]["Params"], np.float64)
    tr = np.asarray(cam["T_Device_Camera"]["Translation"], np.float64)
    qw, qxyz = cam["T_Device_Camera"]["UnitQuaternion"]
    q = np.array(list(qxyz) + [qw], np.float64)
  except (KeyError, TypeError, ValueError) as e:
    raise RecordingError(path, where, "Label, Projection {Name, Params} and T_Device_Camera "
                         "{Translation, UnitQuaternion [w, [x, y, z]]}",
                         f"missing or bad {e}") from None
  if params.ndim != 1 or not np.isfinite(params).all():
    raise RecordingError(path, f"{where}.Projection.Params", "a list of finite numbers",
                         f"{params.tolist()}")
  if model == FISHEYE624 and params.shape != (15,):
    raise RecordingError(path, f"{where}.Projection.Params", f"15 {FISHEYE624} parameters "
                         "(f, cx, cy, k0..k5, p0, p1, s0..s3)", f"{params.size}")
  if tr.shape != (3,) or q.shape != (4,) or abs(np.linalg.norm(q) - 1) > 1e-3:
    raise RecordingError(path, f"{where}.T_Device_Camera", "a 3-vector translation and a unit "
                         "quaternion [w, [x, y, z]]", f"{tr.tolist()}, {q.tolist()}")
  full = FULL_SENSOR_SIZE.get(label)
  if image_size is None:
    if full is None:
      raise RecordingError(path, f"{where}.ImageSizes", f"an image size for camera '{label}' "
                           "(no full-sensor default for this label)")
    image_size = full
  try:
    image_size = (int(image_size[0]), int(image_size[1]))
    if min(image_size) <= 0:
      raise ValueError
  except (IndexError, TypeError, ValueError):
    raise RecordingError(path, f"{where} ImageSizes", "[width, height], positive integers (px)",
                         repr(image_size)) from None
  try:
    time_offset_s = float(cam.get("TimeOffsetSec_Device_Camera", 0.0))
  except (TypeError, ValueError):
    raise RecordingError(path, f"{where}.TimeOffsetSec_Device_Camera", "a number (s)",
                         repr(cam.get("TimeOffsetSec_Device_Camera"))) from None
  radius = FULL_SENSOR_VALID_RADIUS.get(label)
  if radius is not None and full is not None:
    radius *= image_size[0] / full[0]
  return CameraCalibration(
      label=label, model=model, params=params,
      T_device_camera=rotations.make_T(rotations.quat_xyzw_to_mat(q), tr),
      image_size=image_size, serial_number=str(cam.get("SerialNumber", "")),
      time_offset_s=time_offset_s,
      readout_time_s=readout_time_s, valid_radius=radius)


def _parse_cameras(path, where: str, record: dict) -> dict[str, CameraCalibration]:
  cams = record.get("CameraCalibrations")
  if isinstance(cams, str):  # pre-June-2023 records: a Python literal inside a string
    cams = json.loads(cams.replace("True", "true").replace("False", "false").replace("'", '"'))
  if not isinstance(cams, list) or not cams:
    raise RecordingError(path, f"{where}.CameraCalibrations", "a non-empty list of cameras")
  sizes = record.get("ImageSizes")
  if sizes is not None and len(sizes) != len(cams):
    raise RecordingError(path, f"{where}.ImageSizes", f"one [width, height] per camera "
                         f"({len(cams)})", f"{len(sizes)}")
  try:
    readout = {int(i): float(s) for i, s in record.get("ReadoutTimesSec", [])}
  except (TypeError, ValueError):
    raise RecordingError(path, f"{where}.ReadoutTimesSec", "[[camera index, seconds], ...]",
                         repr(record.get("ReadoutTimesSec"))) from None
  out = {}
  for i, cam in enumerate(cams):
    c = parse_camera(path, f"{where}.CameraCalibrations[{i}]", cam,
                     None if sizes is None else sizes[i], readout.get(i))
    out[c.label] = c
  return out


def read_online_calibration(path: str | os.PathLike) -> OnlineCalibrations:
  """Reads slam/online_calibration.jsonl (every MPS version)."""
  path = pathlib.Path(path)
  if not path.is_file():
    raise RecordingError(path, "file", "an existing online_calibration.jsonl")
  times, utcs, cameras = [], [], []
  with open(path, encoding="utf-8") as f:
    for n, line in enumerate(f, 1):
      if not line.strip():
        continue
      try:
        rec = json.loads(line)
        t = int(rec["tracking_timestamp_us"])
      except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise RecordingError(path, f"line {n}", "a JSON object with tracking_timestamp_us",
                             str(e)) from None
      try:
        utcs.append(int(rec.get("utc_timestamp_ns", -1)))
      except (TypeError, ValueError):
        raise RecordingError(path, f"line {n}.utc_timestamp_ns", "an integer (ns), or -1",
                             repr(rec.get("utc_timestamp_ns"))) from None
      times.append(t)
      cameras.append(_parse_cameras(path, f"line {n}", rec))
  if not cameras:
    raise RecordingError(path, "lines", "at least one calibration record", "an empty file")
  return OnlineCalibrations(np.asarray(times, np.int64), np.asarray(utcs, np.int64), tuple(cameras))


def read_device_calibration(path: str | os.PathLike) -> dict[str, CameraCalibration]:
  """Reads a device-calibration JSON object -> {label: CameraCalibration}."""
  path = pathlib.Path(path)
  if not path.is_file():
    raise RecordingError(path, "file", "an existing device-calibration JSON file")
  try:
    doc = json.loads(path.read_text(encoding="utf-8"))
  except json.JSONDecodeError as e:
    raise RecordingError(path, "file", "a JSON object", str(e)) from None
  if not isinstance(doc, dict):
    raise RecordingError(path, "file", "a JSON object with CameraCalibrations", type(doc).__name__)
  return _parse_cameras(path, "$", doc)


def camera_to_json(cam: CameraCalibration) -> dict:
  """CameraCalibration -> its "CameraCalibrations" entry."""
  q = rotations.mat_to_quat_xyzw(cam.T_device_camera[:3, :3])
  return {
      "Calibrated": True,
      "Label": cam.label,
      "Projection": {"Name": cam.model, "Description": "see FisheyeRadTanThinPrism.h",
                     "Params": [float(x) for x in cam.params]},
      "SerialNumber": cam.serial_number,
      "T_Device_Camera": {"Translation": [float(x) for x in cam.T_device_camera[:3, 3]],
                          "UnitQuaternion": [float(q[3]), [float(x) for x in q[:3]]]},
      "TimeOffsetSec_Device_Camera": float(cam.time_offset_s),
  }


def write_device_calibration(path: str | os.PathLike,
                             cameras: Sequence[CameraCalibration]) -> pathlib.Path:
  """Writes a device-calibration JSON (CameraCalibrations + ImageSizes), atomically."""
  doc = {"CameraCalibrations": [camera_to_json(c) for c in cameras],
         "ImageSizes": [list(c.image_size) for c in cameras]}
  readout = [[i, c.readout_time_s] for i, c in enumerate(cameras) if c.readout_time_s is not None]
  if readout:
    doc["ReadoutTimesSec"] = readout
  return write_text_atomic(path, json.dumps(doc, indent=2) + "\n")
