"""Aria MPS recordings: readers and writers for the raw formats, time alignment, rectification.

Formats (official Project Aria MPS column names and JSON keys; see each module's docstring):
  trajectory             slam/closed_loop_trajectory.csv, open_loop_trajectory.csv
  wrist_and_palm         hand_tracking/wrist_and_palm_poses.csv (v1, v2 with normals)
  hand_tracking_results  hand_tracking/hand_tracking_results.csv (v1, v2)
  hand_table             what both hand CSVs share: hand order, confidence rule, v1/v2 columns
  calibration            slam/online_calibration.jsonl, device-calibration JSON
  rgb_video              <name>.mp4 + <name>_rgb_timestamps.csv (recordings without VRS)
  vrs_source             <name>.vrs through the optional projectaria-tools extra
  recording              the folder layout and `load_mps_recording`
  recording_writer       `write_mps_recording` (what the simulated lab writes)
  time_alignment         poses and hands at RGB frame times
  undistort              fisheye RGB -> pinhole (EgoMimic's 480 x 640, f ~ 266.5 px)
Every reader raises `RecordingError` (file, field, expectation) on bad input.
"""

from data_pipelines.aria.calibration import (RGB, CameraCalibration, OnlineCalibrations,
                                             read_device_calibration, read_online_calibration,
                                             write_device_calibration)
from data_pipelines.aria.errors import RecordingError
from data_pipelines.aria.hand_tracking_results import (LANDMARK_NAMES, HandTrackingResults,
                                                       read_hand_tracking_results,
                                                       write_hand_tracking_results)
from data_pipelines.aria.recording import MPSPaths, MPSRecording, find_mps_files, load_mps_recording
from data_pipelines.aria.recording_writer import recording_layout, write_mps_recording
from data_pipelines.aria.rgb_video import (RgbVideoWriter, VideoRgbSource, read_rgb_timestamps,
                                           write_rgb_timestamps, write_rgb_video)
from data_pipelines.aria.time_alignment import (HandSamples, interpolate_T, interpolate_T_world_device,
                                                sample_hand_landmarks, sample_hand_track,
                                                sample_wrist_and_palm)
from data_pipelines.aria.trajectory import (Trajectory, read_closed_loop_trajectory,
                                            read_open_loop_trajectory, trajectory_from_poses,
                                            write_trajectory)
from data_pipelines.aria.wrist_and_palm import (HANDS, WristAndPalmPoses, read_wrist_and_palm_poses,
                                                write_wrist_and_palm_poses)
