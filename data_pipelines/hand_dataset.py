"""TFDS builder of the human (hand) embodiment's episodes (DESIGN.md 3.2): `hand_dataset/<task>`.

One builder config per task (bowl, laundry, groceries: episode_dataset.TASKS). Input, given as
TFDS's manual_dir: a folder of Aria recordings in the layout data_pipelines/aria/recording.py reads
(what `write_mps_recording` writes):

  <root>/<name>.mp4, <name>_rgb_timestamps.csv   RGB video and per-frame device times (or <name>.vrs)
  <root>/<name>_device_calibration.json          camera-rgb calibration (or slam/online_calibration)
  <root>/mps_<name>_vrs/slam/closed_loop_trajectory.csv, hand_tracking/...
  <root>/<name>_episode.json                     optional metadata (task, collection_time_s, points,
                                                 scene, ...): copied into the report; a "task"
                                                 other than the config's skips the recording

Every `mps_<name>_vrs/` folder is one episode; it needs a complete closed-loop trajectory. Output:
array_record files, readable with `tfds.data_source` without TensorFlow. One record per kept RGB
frame, every feature a flat `Tensor`:

  images/head    (H, W, 3) uint8 zlib   the frame undistorted to the upright pinhole (default
                                        (240, 320): EgoMimic's 480 x 640, f = 266.5 px, scaled by
                                        0.5; undistort.upright_pinhole), black outside the lens
  masks/head     (H, W) uint8 zlib      0/1, both hands and forearms (masking.hand_mask: landmarks
                                        when hand_tracking_results.csv exists, else wrist and palm)
  line/head      (2, 2, 2) float32      per hand (left, right) the red line's endpoints (u, v), px
  line/valid     (2,) bool              the hand is tracked and its mask is in view
  proprio        (6,) float32           left xyz, right xyz of each hand's palm (or wrist: `point`)
                                        at the frame time, m, this frame's camera frame; 0 for a
                                        hand not tracked now
  pose_actions   (100, 6) float32       the same points over the next 1 s (chunking.HAND_HORIZON_S,
                                        100 even steps), each taken to world through the SLAM pose
                                        at its own time, then into the camera frame of this frame;
                                        0 where masked
  pose_mask      (100, 2) bool          per hand: step tracked and inside the recording (see below)
  timestamp_ns   () int64               frame capture time, device clock
  episode_id     () int64               hash of the folder name mps_<name>_vrs (episode_dataset)
  step           () int32               index of the frame in the recording's video

The camera frame is OpenCV's (x right, y down, z forward) of the upright pinhole:
T_camera_world(t) = inverse(T_world_device(t) @ T_device_rgb @ T_rgb_pinhole). The masks/line fields
are the same as the robot dataset's (episode_dataset.overlay_features), for the masked and
line-overlaid image variants of the methods (masking.overlay_mode).

Which frames are kept (each count is in the build report):
  - a frame without a SLAM pose at its time (outside the trajectory or in a tracking dropout) is
    dropped (`frames_without_slam_pose`);
  - a frame where neither hand is tracked now is dropped (`frames_without_hand`);
  - a hand not tracked now, or whose chunk has fewer than `min_chunk_valid` (50%) valid steps (it
    leaves the view, or the chunk passes the recording's end), has its whole pose_mask column False
    (`hand_chunks_masked` counts those of kept frames with the hand tracked now);
  - a frame where no hand is left with an unmasked chunk is dropped (`frames_with_short_chunks`):
    the last ~0.5 s of a recording, for instance, are not observations.
A recording with no kept frame, or one that fails to read (RecordingError), is skipped with the
error in the report. Records of a recording are made completely before any is written, so a
recording fails whole (it is held in memory meanwhile: ~300 KB a frame at 240 x 320).

Splits, skipping, the report and the train statistics (embodiment "hand"; proprio counted only where
the hand is tracked) are episode_dataset's. data_pipelines/build.py writes the report and
statistics beside the dataset, and camera.json (the pinhole's K, size and R_rgb_pinhole).
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

import numpy as np
import tensorflow_datasets as tfds

from data_pipelines import hand_frames
from data_pipelines.aria import rotations, time_alignment, undistort
from egomimic_jax.atomic_file import write_text_atomic
from data_pipelines.aria.recording import load_mps_recording
from data_pipelines.episode_dataset import (TASKS, EpisodeBuilder, EpisodeRecords, episode_id,
                                            overlay_features, compress_all, zlib_image)
from data_pipelines.errors import RecordingError
from egomimic_jax.data import chunking, schema

NAME = "hand_dataset"
CAMERA = "camera.json"
METADATA_SUFFIX = "_episode.json"
DEFAULT_IMAGE_HW = (240, 320)
MIN_CHUNK_VALID = 0.5
HAND_MAX_GAP_NS = 150_000_000  # chunk steps between hand samples further apart are not tracked


@dataclasses.dataclass
class HandConfig(tfds.core.BuilderConfig):
  """task: the `task` a recording's metadata must carry when it names one (None: any)."""
  task: str | None = None


def features() -> tfds.features.FeaturesDict:
  C = schema.CHUNK
  return tfds.features.FeaturesDict({
      "images": {"head": zlib_image()},
      **overlay_features(),
      "proprio": tfds.features.Tensor(shape=(schema.HAND_PROPRIO,), dtype=np.float32),
      "pose_actions": tfds.features.Tensor(shape=(C, schema.POSE_DIM), dtype=np.float32),
      "pose_mask": tfds.features.Tensor(shape=(C, 2), dtype=np.bool_),
      "timestamp_ns": tfds.features.Scalar(dtype=np.int64),
      "episode_id": tfds.features.Scalar(dtype=np.int64),
      "step": tfds.features.Scalar(dtype=np.int32),
  })


def read_metadata(path) -> dict:
  """<name>_episode.json -> its JSON object; {} when the file does not exist."""
  path = pathlib.Path(path)
  if not path.is_file():
    return {}
  expected = "a JSON object of episode metadata (task, collection_time_s, points, scene, ...)"
  try:
    obj = json.loads(path.read_text())
  except (ValueError, UnicodeDecodeError) as e:
    raise RecordingError(path, "file", expected, f"unreadable JSON ({e})") from None
  if not isinstance(obj, dict):
    raise RecordingError(path, "file", expected, type(obj).__name__)
  return obj


@dataclasses.dataclass(frozen=True)
class HandOptions:
  """pinhole: the output camera; point: "palm" or "wrist" (proprio and pose_actions);
  min_chunk_valid: a hand's chunk with fewer valid steps than this fraction is masked whole."""
  pinhole: undistort.PinholeCamera
  point: str = "palm"
  min_chunk_valid: float = MIN_CHUNK_VALID


def _frame_selection(has_pose, now_valid, chunk_mask, min_chunk_valid):
  """The drop rule (module docstring) -> keep (M,), per-hand usable (M, 2) and the counts."""
  usable = now_valid & (chunk_mask.mean(1) >= min_chunk_valid)
  tracked = has_pose & now_valid.any(1)
  keep = tracked & usable.any(1)
  counts = {"frames": len(has_pose), "frames_without_slam_pose": int((~has_pose).sum()),
            "frames_without_hand": int((has_pose & ~now_valid.any(1)).sum()),
            "frames_with_short_chunks": int((tracked & ~usable.any(1)).sum()),
            "hand_chunks_masked": int((now_valid & ~usable)[keep].sum())}
  return keep, usable, counts


def recording_steps(mps_dir, options: HandOptions, undistort_maps=None,
                    task: str | None = None, pool=None) -> EpisodeRecords:
  """Reads, validates and converts one recording (module docstring). Raises RecordingError.

  undistort_maps: optional callable(CameraCalibration) -> cv2 maps (a cache shared by recordings
  of one device); by default the maps are built for this recording.
  pool: an executor whose threads compress the images and masks (episode_dataset.compress_all).
  """
  mps_dir = pathlib.Path(mps_dir)
  rec = load_mps_recording(mps_dir, require_hands=False)
  meta_path = mps_dir.parent / f"{rec.name}{METADATA_SUFFIX}"
  meta = read_metadata(meta_path)
  if task is not None and meta.get("task", task) != task:
    raise RecordingError(meta_path, "task", repr(task), repr(meta.get("task")))
  track = hand_frames.hand_track(rec)
  pin = options.pinhole
  T_device_camera = undistort.T_device_pinhole(rec.rgb_calibration, pin)
  frame_ns = rec.rgb.capture_timestamp_ns
  T_camera_world, has_pose = time_alignment.camera_poses(rec.trajectory, frame_ns, T_device_camera)
  now = hand_frames.hands_at_frames(rec, track, frame_ns, rotations.inv_T(T_device_camera))
  world, world_valid = time_alignment.hand_track_world(
      rec.trajectory, track.tracking_timestamp_us, track.points(options.point), track.valid)
  ch = chunking.hand_action_chunks(track.tracking_timestamp_us * 1000, world, world_valid,
                                   frame_ns, T_camera_world, max_gap_ns=HAND_MAX_GAP_NS)
  keep, usable, counts = _frame_selection(has_pose, now.valid, ch.pose_mask,
                                          options.min_chunk_valid)
  if not keep.any():
    raise RecordingError(mps_dir, "frames", "at least one RGB frame with a SLAM pose, a tracked "
                         f"hand and {options.min_chunk_valid:.0%} of its 1 s chunk tracked",
                         f"none of {len(frame_ns)} frames ({counts})")
  pose_mask = ch.pose_mask & usable[:, None, :]
  pose = np.where(np.repeat(pose_mask, 3, -1), ch.pose, 0.0).astype(np.float32)
  proprio = now.points(options.point).reshape(-1, schema.HAND_PROPRIO).astype(np.float32)
  maps = (undistort_maps or (lambda c: undistort.build_undistort_map(c, pin)))(rec.rgb_calibration)
  eid = episode_id(mps_dir)
  idx = np.flatnonzero(keep)
  steps, masks = [], []

  def frames():  # decoded as the compressing threads take them
    for i, frame in rec.rgb.frames(idx):
      mask, line, line_valid = hand_frames.hand_overlay(pin.K, pin.height, pin.width, now, i)
      steps.append((i, line, line_valid))
      masks.append(mask)
      yield lambda frame=frame: undistort.undistort_image(frame, maps)

  images = compress_all(frames(), pool)
  masks = compress_all(masks, pool)
  examples = []
  for (i, line, line_valid), image, mask in zip(steps, images, masks):
    examples.append((f"{eid}_{i}", {
        "images": {"head": image}, "masks": {"head": mask},
        "line": {"head": line, "valid": line_valid}, "proprio": proprio[i],
        "pose_actions": pose[i], "pose_mask": pose_mask[i], "timestamp_ns": frame_ns[i],
        "episode_id": eid, "step": np.int32(i)}))
  head_bytes = sum(z.nbytes for z in images)
  mask_bytes = sum(z.nbytes for z in masks)
  stats_fields = {"proprio": proprio[idx], "proprio_mask": now.valid[idx],
                  "pose_actions": pose[idx], "pose_mask": pose_mask[idx]}
  info = {"name": rec.name, "frames": len(frame_ns),
          "hand_positions": track.path.name,
          "mask_landmarks": rec.hand_tracking is not None,
          "dropped": {k: v for k, v in counts.items() if k.startswith("frames_")}}
  if meta:
    info["metadata"] = meta
  return EpisodeRecords(mps_dir, examples, stats_fields, counts,
                        {"head": head_bytes, "mask": mask_bytes}, info)


class HandDataset(EpisodeBuilder):
  """Human recordings, one record per kept RGB frame (module docstring). Build with
  data_pipelines.build --hand=DIR."""

  VERSION = tfds.core.Version("1.0.0")
  RELEASE_NOTES = {"1.0.0": "Per-frame records: undistorted zlib images, hand masks and lines, "
                            "camera-frame 1 s chunks."}
  BUILDER_CONFIGS = [HandConfig(name=t, task=t, description=d) for t, d in TASKS.items()]
  MANUAL_DOWNLOAD_INSTRUCTIONS = (
      "manual_dir: a folder of Aria recordings in the MPS layout (<name>.mp4, "
      "<name>_rgb_timestamps.csv, <name>_device_calibration.json, mps_<name>_vrs/), e.g. what "
      "data_pipelines.aria.write_mps_recording writes.")
  EMBODIMENT = schema.EMBODIMENT_NAMES[schema.HAND]
  UNIT = "recording"
  EPISODES = "Aria MPS recordings (mps_<name>_vrs/ folders)"
  DESCRIPTION = "Egocentric human recordings (Aria MPS) as per-frame training records."

  def __init__(self, *, image_hw=DEFAULT_IMAGE_HW, point: str = "palm",
               min_chunk_valid: float = MIN_CHUNK_VALID, **kwargs):
    """image_hw: (height, width) of the stored images; point, min_chunk_valid: HandOptions."""
    h, w = (int(x) for x in image_hw)
    if h <= 0 or w <= 0:
      raise ValueError(f"image_hw {tuple(image_hw)}: expected a positive (height, width)")
    if point not in hand_frames.POINTS:
      raise ValueError(f"point {point!r}: expected one of {hand_frames.POINTS}")
    if not 0.0 < min_chunk_valid <= 1.0:
      raise ValueError(f"min_chunk_valid {min_chunk_valid}: expected a fraction in (0, 1]")
    self.options = HandOptions(undistort.upright_pinhole(h, w), point, float(min_chunk_valid))
    self._maps = {}
    super().__init__(**kwargs)

  def record_features(self):
    return features()

  def episode_paths(self, root):
    return sorted(p for p in pathlib.Path(root).glob("mps_*_vrs") if p.is_dir())

  def _undistort_maps(self, cal):
    # Recordings of one device share the intrinsics: the remap grid is built once for them.
    key = (cal.params.tobytes(), tuple(cal.image_size), cal.valid_radius)
    if key not in self._maps:
      self._maps[key] = undistort.build_undistort_map(cal, self.options.pinhole)
    return self._maps[key]

  def read_episode(self, path):
    return recording_steps(path, self.options, self._undistort_maps, self.builder_config.task,
                           self.pool)

  def episode_reader(self):
    # A worker builds each recording's remap grid itself (a few ms at the stored sizes).
    return recording_steps, (self.options, None, self.builder_config.task)

  def write_beside(self, dataset_dir, root):
    pin = self.options.pinhole
    write_text_atomic(pathlib.Path(dataset_dir) / CAMERA, json.dumps({
        "model": "pinhole", "height": pin.height, "width": pin.width, "K": pin.K.tolist(),
        "R_rgb_pinhole": pin.R_camera_pinhole.tolist(),
        "frame": "OpenCV axes (x right, y down, z forward); proprio and pose_actions are in this "
                 "camera's frame at each record's time",
        "point": self.options.point, "min_chunk_valid": self.options.min_chunk_valid,
        "horizon_s": chunking.HAND_HORIZON_S}, indent=1))
