"""Writing a whole recording in the layout `load_mps_recording` reads (and a lab would have).

Every file is written under a temporary name and renamed into place when complete; the closed-loop
trajectory, which `find_mps_files` looks for first, is written last, so a folder with it holds a
complete recording.
"""

from __future__ import annotations

import os
import pathlib
from typing import Sequence

import numpy as np

from data_pipelines.aria.calibration import CameraCalibration, write_device_calibration
from data_pipelines.aria.hand_tracking_results import HandTrackingResults, write_hand_tracking_results
from data_pipelines.aria.recording import DEVICE_CALIBRATION_SUFFIX, MPSPaths
from data_pipelines.aria.rgb_video import timestamps_path_for, write_rgb_video
from data_pipelines.aria.trajectory import CLOSED_LOOP, OPEN_LOOP, Trajectory, write_trajectory
from data_pipelines.aria.wrist_and_palm import WristAndPalmPoses, write_wrist_and_palm_poses


def recording_layout(root: str | os.PathLike, name: str, slam_dir: str = "slam") -> MPSPaths:
  """Final paths of every file of recording `name` under `root` (nothing is created)."""
  root = pathlib.Path(root)
  mps = root / f"mps_{name}_vrs"
  slam = mps / slam_dir
  video = root / f"{name}.mp4"
  return MPSPaths(
      mps_dir=mps, name=name, slam_dir=slam,
      closed_loop_trajectory=slam / "closed_loop_trajectory.csv",
      open_loop_trajectory=slam / "open_loop_trajectory.csv",
      online_calibration=slam / "online_calibration.jsonl",
      device_calibration=root / f"{name}{DEVICE_CALIBRATION_SUFFIX}",
      wrist_and_palm_poses=mps / "hand_tracking" / "wrist_and_palm_poses.csv",
      hand_tracking_results=mps / "hand_tracking" / "hand_tracking_results.csv",
      vrs=root / f"{name}.vrs", video=video, rgb_timestamps=timestamps_path_for(video))


def write_mps_recording(root: str | os.PathLike, name: str, *, trajectory: Trajectory,
                        cameras: Sequence[CameraCalibration],
                        wrist_and_palm: WristAndPalmPoses | None = None,
                        hand_tracking: HandTrackingResults | None = None,
                        frames_rgb: np.ndarray | Sequence[np.ndarray] | None = None,
                        capture_timestamp_ns: np.ndarray | None = None, fps: float = 30.0,
                        open_loop: Trajectory | None = None) -> MPSPaths:
  """Writes a recording without VRS: MPS folder, device calibration and (optionally) the RGB video.

  Args:
    root, name: files go to <root>/<name>.mp4, <root>/mps_<name>_vrs/..., see recording_layout.
    trajectory: closed-loop trajectory (e.g. from trajectory_from_poses).
    cameras: calibrations for <name>_device_calibration.json; must include "camera-rgb" at the size
      of `frames_rgb`.
    wrist_and_palm, hand_tracking: hand files (at least one, for a usable human recording).
    frames_rgb: (N, H, W, 3) uint8 raw fisheye RGB frames, with (N,) device-clock
      capture_timestamp_ns; for long recordings write them with rgb_video.RgbVideoWriter to
      layout.video instead and leave these None.
    open_loop: an open-loop trajectory to write as well.
  """
  if trajectory.kind != CLOSED_LOOP or (open_loop is not None and open_loop.kind != OPEN_LOOP):
    raise ValueError("trajectory must be closed-loop and open_loop open-loop")
  layout = recording_layout(root, name)
  write_device_calibration(layout.device_calibration, cameras)
  if frames_rgb is not None:
    write_rgb_video(layout.video, frames_rgb, capture_timestamp_ns, fps)
  if wrist_and_palm is not None:
    write_wrist_and_palm_poses(layout.wrist_and_palm_poses, wrist_and_palm)
  if hand_tracking is not None:
    write_hand_tracking_results(layout.hand_tracking_results, hand_tracking)
  if open_loop is not None:
    write_trajectory(layout.open_loop_trajectory, open_loop)
  write_trajectory(layout.closed_loop_trajectory, trajectory)
  return layout
