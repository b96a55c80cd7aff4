"""One human recording as a lab has it on disk: MPS outputs plus the RGB stream.

  <root>/
    <name>.vrs                         raw recording (RGB read through projectaria-tools), or, for a
    <name>.mp4                         recording without VRS: the RGB video,
    <name>_rgb_timestamps.csv          its per-frame device timestamps (see rgb_video), and
    <name>_device_calibration.json     the device's camera calibration (see calibration)
    mps_<name>_vrs/
      slam/ (older MPS: trajectory/)   closed_loop_trajectory.csv, open_loop_trajectory.csv,
                                       online_calibration.jsonl
      hand_tracking/                   wrist_and_palm_poses.csv, hand_tracking_results.csv

The RGB camera calibration is, in order of preference: the online_calibration.jsonl record nearest
the middle of the trajectory, <name>_device_calibration.json, the VRS factory calibration. It is
rescaled to the RGB frames' size when that differs.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import re

import numpy as np

from data_pipelines.aria import calibration as calib_lib
from data_pipelines.aria.calibration import CameraCalibration, OnlineCalibrations
from data_pipelines.aria.errors import RecordingError
from data_pipelines.aria.hand_tracking_results import HandTrackingResults, read_hand_tracking_results
from data_pipelines.aria.rgb_video import VideoRgbSource, timestamps_path_for
from data_pipelines.aria.trajectory import Trajectory, read_closed_loop_trajectory
from data_pipelines.aria.vrs_source import VrsRgbSource, projectaria_tools_available
from data_pipelines.aria.wrist_and_palm import WristAndPalmPoses, read_wrist_and_palm_poses

SLAM_DIRS = ("slam", "trajectory")  # newer MPS name first
DEVICE_CALIBRATION_SUFFIX = "_device_calibration.json"


@dataclasses.dataclass(frozen=True)
class MPSPaths:
  """Where each part of a recording is; None for parts that are absent."""
  mps_dir: pathlib.Path
  name: str
  slam_dir: pathlib.Path
  closed_loop_trajectory: pathlib.Path
  open_loop_trajectory: pathlib.Path | None
  online_calibration: pathlib.Path | None
  device_calibration: pathlib.Path | None
  wrist_and_palm_poses: pathlib.Path | None
  hand_tracking_results: pathlib.Path | None
  vrs: pathlib.Path | None
  video: pathlib.Path | None
  rgb_timestamps: pathlib.Path | None


def recording_name(mps_dir: str | os.PathLike) -> str:
  """mps_<name>_vrs -> <name>; any other folder name is the name itself."""
  base = pathlib.Path(mps_dir).name
  m = re.fullmatch(r"mps_(.+)_vrs", base)
  return m.group(1) if m else base


def _existing(path: pathlib.Path) -> pathlib.Path | None:
  return path if path.is_file() else None


def find_mps_files(mps_dir: str | os.PathLike, video_path: str | os.PathLike | None = None,
                   rgb_timestamps_path: str | os.PathLike | None = None,
                   device_calibration_path: str | os.PathLike | None = None) -> MPSPaths:
  """Locates the files of a recording (see the module docstring for the layout).

  Raises:
    RecordingError: no MPS folder, no slam/ or trajectory/ folder, or no closed-loop trajectory.
  """
  mps_dir = pathlib.Path(mps_dir)
  if not mps_dir.is_dir():
    raise RecordingError(mps_dir, "folder", "an MPS output folder (mps_<name>_vrs/)")
  slam = next((mps_dir / d for d in SLAM_DIRS if (mps_dir / d).is_dir()), None)
  if slam is None:
    raise RecordingError(mps_dir, "folder", "a SLAM folder 'slam/' (or 'trajectory/' from older MPS)")
  closed = slam / "closed_loop_trajectory.csv"
  if not closed.is_file():
    raise RecordingError(closed, "file", "the MPS closed-loop trajectory")
  name = recording_name(mps_dir)
  root = mps_dir.parent
  hands = mps_dir / "hand_tracking"
  video = pathlib.Path(video_path) if video_path else root / f"{name}.mp4"
  timestamps = (pathlib.Path(rgb_timestamps_path) if rgb_timestamps_path
                else timestamps_path_for(video))
  device_calib = (pathlib.Path(device_calibration_path) if device_calibration_path
                  else root / f"{name}{DEVICE_CALIBRATION_SUFFIX}")
  if device_calibration_path and not device_calib.is_file():
    raise RecordingError(device_calib, "file", "an existing device-calibration JSON")
  return MPSPaths(
      mps_dir=mps_dir, name=name, slam_dir=slam, closed_loop_trajectory=closed,
      open_loop_trajectory=_existing(slam / "open_loop_trajectory.csv"),
      online_calibration=_existing(slam / "online_calibration.jsonl"),
      device_calibration=_existing(device_calib),
      wrist_and_palm_poses=_existing(hands / "wrist_and_palm_poses.csv"),
      hand_tracking_results=_existing(hands / "hand_tracking_results.csv"),
      vrs=_existing(root / f"{name}.vrs"), video=_existing(video),
      rgb_timestamps=_existing(timestamps))


@dataclasses.dataclass(frozen=True)
class MPSRecording:
  """A loaded recording. Frames: device (T_world_device), RGB camera (rgb_calibration.T_device_camera).

  Attributes:
    paths: where everything came from.
    trajectory: closed-loop trajectory (~1 kHz).
    wrist_and_palm: hand_tracking/wrist_and_palm_poses.csv, or None if absent.
    hand_tracking: hand_tracking/hand_tracking_results.csv, or None if absent.
    rgb_calibration: camera-rgb calibration at the RGB frames' image size.
    online_calibration: all online calibration records, or None.
    rgb: VideoRgbSource or VrsRgbSource (`capture_timestamp_ns`, `frames()`), or None (rgb="none").
  """
  paths: MPSPaths
  trajectory: Trajectory
  wrist_and_palm: WristAndPalmPoses | None
  hand_tracking: HandTrackingResults | None
  rgb_calibration: CameraCalibration
  online_calibration: OnlineCalibrations | None
  rgb: VideoRgbSource | VrsRgbSource | None

  @property
  def name(self) -> str:
    return self.paths.name


def _check_overlap(path, t_us: np.ndarray, traj: Trajectory, field: str) -> None:
  a, b = traj.tracking_timestamp_us[0], traj.tracking_timestamp_us[-1]
  if t_us[-1] < a or t_us[0] > b:
    raise RecordingError(path, field, f"device times overlapping the trajectory's [{a}, {b}] us",
                         f"[{t_us[0]}, {t_us[-1]}] us (files of different recordings?)")


def _open_rgb(paths: MPSPaths, rgb: str):
  if rgb not in ("auto", "vrs", "video", "none"):
    raise ValueError(f"rgb must be 'auto', 'vrs', 'video' or 'none', got {rgb!r}")
  if rgb == "none":
    return None
  if rgb == "vrs" or (rgb == "auto" and paths.vrs and projectaria_tools_available()):
    if paths.vrs is None:
      raise RecordingError(paths.mps_dir.parent / f"{paths.name}.vrs", "file", "the recording's VRS")
    return VrsRgbSource(paths.vrs)
  if paths.video is None or paths.rgb_timestamps is None:
    missing = paths.mps_dir.parent / (f"{paths.name}.mp4" if paths.video is None
                                      else f"{paths.name}_rgb_timestamps.csv")
    raise RecordingError(missing, "file", "an RGB source: <name>.vrs with projectaria-tools "
                         "installed, or <name>.mp4 with <name>_rgb_timestamps.csv")
  return VideoRgbSource(paths.video, paths.rgb_timestamps)


def _rgb_calibration(paths: MPSPaths, online, traj: Trajectory, source) -> CameraCalibration:
  if online is not None:
    mid = (traj.tracking_timestamp_us[0] + traj.tracking_timestamp_us[-1]) // 2
    k = int(np.argmin(np.abs(online.tracking_timestamp_us - mid)))
    if calib_lib.RGB not in online.cameras[k]:
      raise RecordingError(paths.online_calibration, f"record {k + 1}.CameraCalibrations",
                           f"a '{calib_lib.RGB}' camera")
    cam = online.cameras[k][calib_lib.RGB]
  elif paths.device_calibration is not None:
    cams = calib_lib.read_device_calibration(paths.device_calibration)
    if calib_lib.RGB not in cams:
      raise RecordingError(paths.device_calibration, "CameraCalibrations",
                           f"a '{calib_lib.RGB}' camera", f"{sorted(cams)}")
    cam = cams[calib_lib.RGB]
  elif isinstance(source, VrsRgbSource):
    cam = source.calibration()
  else:
    raise RecordingError(paths.mps_dir, "calibration", "slam/online_calibration.jsonl, "
                         f"<root>/{paths.name}{DEVICE_CALIBRATION_SUFFIX} or a VRS file")
  if source is not None and tuple(source.image_size) != tuple(cam.image_size):
    w, h = source.image_size
    if abs(w / cam.image_size[0] - h / cam.image_size[1]) > 1e-6:
      raise RecordingError(source.image_path, "image size",
                           f"a uniform scaling of the calibrated {cam.image_size}", f"{(w, h)}")
    cam = cam.rescaled(w, h)
  return cam


def load_mps_recording(mps_dir: str | os.PathLike, rgb: str = "auto", require_hands: bool = True,
                       video_path=None, rgb_timestamps_path=None,
                       device_calibration_path=None) -> MPSRecording:
  """Loads and cross-checks a recording.

  Args:
    mps_dir: the mps_<name>_vrs folder.
    rgb: "auto" (VRS if projectaria-tools is installed and <name>.vrs exists, else the video),
      "vrs", "video", or "none" (no RGB; calibration still required).
    require_hands: at least one hand-tracking file with at least one tracked hand.
    video_path, rgb_timestamps_path, device_calibration_path: override the default locations.

  Raises:
    RecordingError: any missing, malformed or mutually inconsistent part (hand or RGB times that do
      not overlap the trajectory, RGB size not a scaling of the calibrated size, ...).
  """
  paths = find_mps_files(mps_dir, video_path, rgb_timestamps_path, device_calibration_path)
  traj = read_closed_loop_trajectory(paths.closed_loop_trajectory)
  wrist = hand = None
  if paths.wrist_and_palm_poses:
    wrist = read_wrist_and_palm_poses(paths.wrist_and_palm_poses, require_tracked=require_hands)
    _check_overlap(paths.wrist_and_palm_poses, wrist.tracking_timestamp_us, traj,
                   "tracking_timestamp_us")
  if paths.hand_tracking_results:
    hand = read_hand_tracking_results(paths.hand_tracking_results, require_tracked=require_hands)
    _check_overlap(paths.hand_tracking_results, hand.tracking_timestamp_us, traj,
                   "tracking_timestamp_us")
  if require_hands and wrist is None and hand is None:
    raise RecordingError(paths.mps_dir / "hand_tracking", "files",
                         "wrist_and_palm_poses.csv and/or hand_tracking_results.csv")
  source = _open_rgb(paths, rgb)
  if source is not None:
    _check_overlap(source.timestamps_path, source.capture_timestamp_ns // 1000, traj,
                   "capture_timestamp_ns")
  online = (calib_lib.read_online_calibration(paths.online_calibration)
            if paths.online_calibration else None)
  return MPSRecording(paths=paths, trajectory=traj, wrist_and_palm=wrist, hand_tracking=hand,
                      rgb_calibration=_rgb_calibration(paths, online, traj, source),
                      online_calibration=online, rgb=source)
