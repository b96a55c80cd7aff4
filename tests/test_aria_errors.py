"""Bad recordings fail with a RecordingError that names the file, the field and the expectation."""

import dataclasses
import json
import re

import numpy as np
import pytest

from data_pipelines import aria
from data_pipelines.aria.synthetic import aria_rgb_calibration as rgb_camera
from data_pipelines.aria.synthetic import hand_tracks, head_trajectory


@pytest.fixture
def trajectory_csv(tmp_path):
  return aria.write_trajectory(tmp_path / "closed_loop_trajectory.csv", head_trajectory(seconds=0.05))


def edit(path, fn):
  lines = path.read_text().splitlines()
  path.write_text("\n".join(fn(lines)) + "\n")
  return path


def test_renamed_column(trajectory_csv):
  edit(trajectory_csv, lambda ls: [ls[0].replace("qw_world_device", "qw_world_dev")] + ls[1:])
  with pytest.raises(aria.RecordingError) as e:
    aria.read_closed_loop_trajectory(trajectory_csv)
  assert e.value.path == str(trajectory_csv) and e.value.field == "column 'qw_world_device'"
  assert "a column of that name in the header" in str(e.value)
  assert "unexpected column 'qw_world_dev'" in str(e.value)


def test_missing_column(tmp_path):
  poses, _ = hand_tracks()
  path = aria.write_wrist_and_palm_poses(tmp_path / "wrist_and_palm_poses.csv", poses)
  edit(path, lambda ls: [",".join(row.split(",")[:-1]) for row in ls])  # drop nz_right_wrist_device
  with pytest.raises(aria.RecordingError, match=re.escape("column 'nz_right_wrist_device'")):
    aria.read_wrist_and_palm_poses(path)


def test_non_monotonic_timestamps(trajectory_csv):
  edit(trajectory_csv, lambda ls: ls[:5] + [ls[6], ls[5]] + ls[7:])
  with pytest.raises(aria.RecordingError, match=r"column 'tracking_timestamp_us' line 7: expected "
                     r"strictly increasing timestamps"):
    aria.read_closed_loop_trajectory(trajectory_csv)


def test_empty_and_header_only_files(tmp_path, trajectory_csv):
  empty = tmp_path / "empty.csv"
  empty.write_text("")
  with pytest.raises(aria.RecordingError, match="header.*an empty file"):
    aria.read_closed_loop_trajectory(empty)
  edit(trajectory_csv, lambda ls: ls[:1])
  with pytest.raises(aria.RecordingError, match="rows: expected at least one data row"):
    aria.read_closed_loop_trajectory(trajectory_csv)
  with pytest.raises(aria.RecordingError, match="expected an existing CSV file"):
    aria.read_closed_loop_trajectory(tmp_path / "absent.csv")


def test_bad_value_and_short_row(trajectory_csv):
  edit(trajectory_csv, lambda ls: ls[:3] + [ls[3].rsplit(",", 1)[0] + ",abc"] + ls[4:])
  with pytest.raises(aria.RecordingError,
                     match=r"column 'quality_score' line 4: expected a number; found 'abc'"):
    aria.read_closed_loop_trajectory(trajectory_csv)
  edit(trajectory_csv, lambda ls: ls[:2] + [ls[2].rsplit(",", 1)[0]] + ls[3:])
  with pytest.raises(aria.RecordingError, match=r"line 3: expected 20 fields"):
    aria.read_closed_loop_trajectory(trajectory_csv)


def test_zero_quaternion(trajectory_csv):
  def zero(ls):
    row = ls[2].split(",")
    row[6:10] = ["0", "0", "0", "0"]
    return ls[:2] + [",".join(row)] + ls[3:]
  edit(trajectory_csv, zero)
  with pytest.raises(aria.RecordingError, match="line 3: expected a finite translation and a unit"):
    aria.read_closed_loop_trajectory(trajectory_csv)


def test_no_tracked_hand(tmp_path):
  poses, results = hand_tracks()
  none = np.full_like(poses.confidence, -1.0)
  path = aria.write_wrist_and_palm_poses(
      tmp_path / "wrist_and_palm_poses.csv",
      aria.WristAndPalmPoses(poses.tracking_timestamp_us, none, poses.wrist_device, poses.palm_device))
  with pytest.raises(aria.RecordingError) as e:
    aria.read_wrist_and_palm_poses(path)
  assert "left_tracking_confidence/right_tracking_confidence" in str(e.value)
  assert "at least one row with a tracked hand (confidence > 0)" in str(e.value)
  assert not aria.read_wrist_and_palm_poses(path, require_tracked=False).valid.any()
  path = aria.write_hand_tracking_results(
      tmp_path / "hand_tracking_results.csv",
      aria.HandTrackingResults(results.tracking_timestamp_us, none, results.landmarks_device,
                               results.T_device_wrist))
  with pytest.raises(aria.RecordingError, match="tracked hand"):
    aria.read_hand_tracking_results(path)


def test_partial_normal_columns(tmp_path):
  poses, _ = hand_tracks()
  path = aria.write_wrist_and_palm_poses(tmp_path / "wrist_and_palm_poses.csv", poses)
  edit(path, lambda ls: [ls[0].replace("nx_left_palm_device", "nx_left_palm")] + ls[1:])
  with pytest.raises(aria.RecordingError, match="all 12 normal columns of a v2 file, or none"):
    aria.read_wrist_and_palm_poses(path)


def test_bad_calibration(tmp_path):
  good = aria.calibration.camera_to_json(rgb_camera())
  path = tmp_path / "online_calibration.jsonl"
  path.write_text(json.dumps({"tracking_timestamp_us": 1, "utc_timestamp_ns": -1,
                              "CameraCalibrations": [good], "ImageSizes": [[1408, 1408], [640, 480]]}))
  with pytest.raises(aria.RecordingError, match=r"line 1.ImageSizes: expected one \[width, height\]"):
    aria.read_online_calibration(path)
  bad = dict(good, Projection=dict(good["Projection"], Params=good["Projection"]["Params"][:12]))
  path.write_text(json.dumps({"tracking_timestamp_us": 1, "CameraCalibrations": [bad]}))
  with pytest.raises(aria.RecordingError, match="Projection.Params: expected 15"):
    aria.read_online_calibration(path)
  path.write_text('{"tracking_timestamp_us": 1, "CameraCalib')
  with pytest.raises(aria.RecordingError, match="line 1: expected a JSON object"):
    aria.read_online_calibration(path)
  dev = tmp_path / "x_device_calibration.json"
  dev.write_text(json.dumps({"ImuCalibrations": []}))
  with pytest.raises(aria.RecordingError, match="CameraCalibrations: expected a non-empty list"):
    aria.read_device_calibration(dev)


def test_old_style_string_calibration(tmp_path):
  cam = aria.calibration.camera_to_json(rgb_camera())
  path = tmp_path / "online_calibration.jsonl"
  path.write_text(json.dumps({"tracking_timestamp_us": "1", "utc_timestamp_ns": "-1",
                              "CameraCalibrations": str([cam])}) + "\n")
  got = aria.read_online_calibration(path).cameras[0][aria.RGB]
  assert got.image_size == (2880, 2880)  # no ImageSizes: full sensor
  np.testing.assert_allclose(got.params, rgb_camera().params)


def recording(tmp_path, hand_offset_us=0, frames=5):
  poses, results = hand_tracks(t0_us=5_000_000 + hand_offset_us)
  t_ns = 5_000_000_000 + np.arange(frames) * 33_333_333
  return aria.write_mps_recording(tmp_path, "r", trajectory=head_trajectory(seconds=0.5),
                                  cameras=[rgb_camera(32)], wrist_and_palm=poses,
                                  frames_rgb=np.zeros((frames, 32, 32, 3), np.uint8),
                                  capture_timestamp_ns=t_ns)


def test_recording_inconsistencies(tmp_path):
  layout = recording(tmp_path / "a", hand_offset_us=60_000_000)
  with pytest.raises(aria.RecordingError, match="wrist_and_palm_poses.csv: tracking_timestamp_us: "
                     "expected device times overlapping the trajectory"):
    aria.load_mps_recording(layout.mps_dir)
  layout = recording(tmp_path / "b")
  edit(layout.rgb_timestamps, lambda ls: ls[:-1])
  with pytest.raises(aria.RecordingError, match="rows: expected one row per frame of r.mp4 .5 frames."):
    aria.load_mps_recording(layout.mps_dir)
  layout.rgb_timestamps.unlink()
  with pytest.raises(aria.RecordingError, match="expected an RGB source"):
    aria.load_mps_recording(layout.mps_dir)
  assert aria.load_mps_recording(layout.mps_dir, rgb="none").rgb is None
  layout.wrist_and_palm_poses.unlink()
  with pytest.raises(aria.RecordingError, match="hand_tracking: files: expected wrist_and_palm_poses"):
    aria.load_mps_recording(layout.mps_dir, rgb="none")
  layout.closed_loop_trajectory.unlink()
  with pytest.raises(aria.RecordingError, match="closed_loop_trajectory.csv: file"):
    aria.load_mps_recording(layout.mps_dir, rgb="none")
  layout.slam_dir.rmdir()
  with pytest.raises(aria.RecordingError, match="expected a SLAM folder 'slam/'"):
    aria.load_mps_recording(layout.mps_dir)


def test_rgb_size_not_a_scaling_of_the_calibration(tmp_path):
  layout = recording(tmp_path)
  off_size = dataclasses.replace(rgb_camera(32), image_size=(32, 40))
  aria.write_device_calibration(layout.device_calibration, [off_size])
  with pytest.raises(aria.RecordingError, match=r"r.mp4: image size: expected a uniform scaling"):
    aria.load_mps_recording(layout.mps_dir)


def test_non_finite_value_of_a_tracked_hand(tmp_path):
  poses, _ = hand_tracks()
  path = aria.write_wrist_and_palm_poses(tmp_path / "wrist_and_palm_poses.csv", poses)
  cols = path.read_text().splitlines()[0].split(",")
  row = 1 + int(np.flatnonzero(poses.valid[:, 1])[0])  # a line where the right hand is tracked
  k = cols.index("ty_right_palm_device")

  def put_nan(lines, row=row):
    fields = lines[row].split(",")
    fields[k] = "nan"
    return lines[:row] + [",".join(fields)] + lines[row + 1:]

  edit(path, put_nan)
  with pytest.raises(aria.RecordingError, match=rf"column 'ty_right_palm_device' line {row + 1}: "
                     "expected a finite number where the right hand is tracked"):
    aria.read_wrist_and_palm_poses(path)
  # The same value in a row where that hand is not tracked is ignored (and zeroed).
  path = aria.write_wrist_and_palm_poses(tmp_path / "w2.csv", poses)
  untracked = np.flatnonzero(~poses.valid[:, 1])
  assert untracked.size, "the synthetic tracks have dropouts"
  edit(path, lambda ls: put_nan(ls, 1 + int(untracked[0])))
  got = aria.read_wrist_and_palm_poses(path)
  np.testing.assert_array_equal(got.palm_device[untracked[0], 1], 0.0)


def test_text_that_is_not_utf8(trajectory_csv):
  trajectory_csv.write_bytes(trajectory_csv.read_bytes().replace(b"\n", b"\n\xff", 1))
  with pytest.raises(aria.RecordingError, match=r"closed_loop_trajectory.csv: file: expected "
                     r"UTF-8 text; found byte b'\\xff' at offset"):
    aria.read_closed_loop_trajectory(trajectory_csv)


@pytest.mark.parametrize("change, field", [
    (lambda c, r: r.update(ImageSizes=[[1408]]), r"ImageSizes: expected \[width, height\]"),
    (lambda c, r: r.update(ImageSizes=[["a", "b"]]), r"ImageSizes: expected \[width, height\]"),
    (lambda c, r: c.update(TimeOffsetSec_Device_Camera="x"),
     r"TimeOffsetSec_Device_Camera: expected a number \(s\); found 'x'"),
    (lambda c, r: r.update(ReadoutTimesSec=[[2]]), r"ReadoutTimesSec: expected \[\[camera index"),
    (lambda c, r: c["T_Device_Camera"].update(UnitQuaternion=[1.0, [0.0, 0.0]]),
     "T_Device_Camera: expected a 3-vector translation and a unit quaternion"),
    (lambda c, r: c["Projection"]["Params"].__setitem__(0, float("nan")),
     "Projection.Params: expected a list of finite numbers"),
    (lambda c, r: r.update(utc_timestamp_ns="abc"),
     r"line 1.utc_timestamp_ns: expected an integer \(ns\), or -1; found 'abc'"),
])
def test_bad_calibration_values(tmp_path, change, field):
  cam = aria.calibration.camera_to_json(rgb_camera())
  rec = {"tracking_timestamp_us": 1, "utc_timestamp_ns": -1, "CameraCalibrations": [cam]}
  change(cam, rec)
  path = tmp_path / "online_calibration.jsonl"
  path.write_text(json.dumps(rec))
  with pytest.raises(aria.RecordingError, match=f"online_calibration.jsonl: .*{field}"):
    aria.read_online_calibration(path)
