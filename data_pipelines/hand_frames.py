"""The hands of a human recording at its RGB frame times: camera-frame points, masks and lines.

Which file gives what (a recording has one or both MPS hand files):
  positions (wrist, palm)   hand_tracking/wrist_and_palm_poses.csv, else hand_tracking_results.csv
                            (wrist = origin of T_device_wrist, palm = landmark 20, palm_center);
  mask landmarks            hand_tracking_results.csv's 21 landmarks when the file exists, else the
                            mask is drawn from the wrist and palm alone (masking.hand_mask);
  forearm                   from the wrist toward an elbow guessed from the head pose and gravity
                            (masking.elbow_guess, forearm_direction; MPS tracks no elbow).
A hand is tracked at a frame time as data_pipelines/aria/time_alignment.sample_hand_track decides
(between two tracked samples at most 150 ms apart, or within 17 ms of one).

Frames: the camera is the undistorted pinhole of the dataset (undistort.PinholeCamera, OpenCV axes),
rigidly on the device: T_camera_device = inverse(T_device_rgb @ T_rgb_pinhole). Points measured at a
frame's own time need only that transform; points of other times go through the world (SLAM).
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

from data_pipelines.aria import time_alignment
from data_pipelines.aria.hand_tracking_results import NUM_LANDMARKS, PALM_LANDMARK
from data_pipelines.aria.recording import MPSRecording
from data_pipelines.errors import RecordingError
from egomimic_jax.data import masking

POINTS = ("palm", "wrist")


@dataclasses.dataclass(frozen=True)
class HandTrack:
  """A recording's hand positions at their own sample times, hand axis (left, right).

  path: the file they came from. tracking_timestamp_us: (N,) int64. confidence: (N, 2), <= 0 where
  the hand is missing. wrist_device, palm_device: (N, 2, 3) m, device frame at each sample's time.
  """
  path: pathlib.Path
  tracking_timestamp_us: np.ndarray
  confidence: np.ndarray
  wrist_device: np.ndarray
  palm_device: np.ndarray

  @property
  def valid(self) -> np.ndarray:
    return self.confidence > 0

  def points(self, point: str) -> np.ndarray:
    """(N, 2, 3) positions of `point` ("palm" or "wrist")."""
    return self.palm_device if point == "palm" else self.wrist_device


def hand_track(rec: MPSRecording) -> HandTrack:
  """The position track of a recording (module docstring). Raises RecordingError when there is no
  hand file or no sample with a tracked hand."""
  if rec.wrist_and_palm is not None:
    w = rec.wrist_and_palm
    track = HandTrack(rec.paths.wrist_and_palm_poses, w.tracking_timestamp_us, w.confidence,
                      w.wrist_device, w.palm_device)
  elif rec.hand_tracking is not None:
    h = rec.hand_tracking
    track = HandTrack(rec.paths.hand_tracking_results, h.tracking_timestamp_us, h.confidence,
                      h.T_device_wrist[..., :3, 3], h.landmarks_device[:, :, PALM_LANDMARK])
  else:
    raise RecordingError(rec.paths.mps_dir / "hand_tracking", "files",
                         "wrist_and_palm_poses.csv and/or hand_tracking_results.csv")
  if not track.valid.any():
    raise RecordingError(track.path, "left_tracking_confidence/right_tracking_confidence",
                         "at least one row with a tracked hand (confidence > 0)",
                         f"no tracked hand in {len(track.tracking_timestamp_us)} rows")
  return track


@dataclasses.dataclass(frozen=True)
class HandsAtFrames:
  """Both hands at M frame times, in each frame's camera frame (m), zeros where not tracked.

  valid: (M, 2) bool. wrist, palm: (M, 2, 3). landmarks: (M, 2, 21, 3) or None (no
  hand_tracking_results.csv); landmark_valid: (M, 2) bool or None.
  """
  valid: np.ndarray
  wrist: np.ndarray
  palm: np.ndarray
  landmarks: np.ndarray | None
  landmark_valid: np.ndarray | None
  up: np.ndarray | None = None  # (M, 3) against gravity in each frame's camera frame (SLAM)

  def points(self, point: str) -> np.ndarray:
    return self.palm if point == "palm" else self.wrist


def _to_camera(T_camera_device: np.ndarray, p: np.ndarray, valid: np.ndarray) -> np.ndarray:
  """(M, 2, ..., 3) device-frame points -> camera frame, zeroed where (M, 2) is False."""
  out = p @ T_camera_device[:3, :3].T + T_camera_device[:3, 3]
  return np.where(valid.reshape(valid.shape + (1,) * (p.ndim - 2)), out, 0.0)


def hands_at_frames(rec: MPSRecording, track: HandTrack, frame_ns: np.ndarray,
                    T_camera_device: np.ndarray) -> HandsAtFrames:
  """Samples `track` (and the landmarks, if any) at (M,) frame times, in the camera frame."""
  s = time_alignment.sample_hand_track(track.tracking_timestamp_us, track.valid, track.confidence,
                                       {"wrist": track.wrist_device, "palm": track.palm_device},
                                       frame_ns)
  landmarks = landmark_valid = None
  if rec.hand_tracking is not None:
    lm = time_alignment.sample_hand_landmarks(rec.hand_tracking, frame_ns)
    landmark_valid = lm.valid
    landmarks = _to_camera(T_camera_device, lm.values["landmarks_device"], landmark_valid)
  # Gravity in the camera frame, for the forearm's direction (masking.elbow_guess).
  T_wd, _ = time_alignment.interpolate_T_world_device(rec.trajectory, frame_ns, max_gap_us=None)
  g = rec.trajectory.gravity_world[len(rec.trajectory) // 2]
  up_world = -g / max(np.linalg.norm(g), 1e-9)
  R_world_camera = T_wd[:, :3, :3] @ T_camera_device[:3, :3].T
  up = np.einsum("mji,j->mi", R_world_camera, up_world)
  return HandsAtFrames(s.valid, _to_camera(T_camera_device, s.values["wrist"], s.valid),
                       _to_camera(T_camera_device, s.values["palm"], s.valid), landmarks,
                       landmark_valid, up)


@functools.partial(jax.jit, static_argnames=("height", "width"))
def _overlay(K, wrist, palm, valid, landmarks, landmark_valid, up, *, height, width):
  def one(side, w, p, v, lm, lv):
    lv = None if lv is None else jnp.broadcast_to(lv, (NUM_LANDMARKS,))
    # The camera sits at the eyes; its x axis is the view's rightward axis (upright pinhole).
    elbow = masking.elbow_guess(jnp.zeros(3), jnp.array([1.0, 0.0, 0.0]), side, up)
    fore = masking.forearm_direction(w, p, elbow)
    m = masking.hand_mask(K, height, width, w, p, lm, lv, forearm_dir=fore, valid=v)
    line, ok = masking.hand_line(m, w, p, K)
    return m, line, ok & v

  masks, lines, ok = jax.vmap(one)(jnp.arange(2), wrist, palm, valid, landmarks, landmark_valid)
  return jnp.any(masks, 0), lines, ok


def hand_overlay(K: np.ndarray, height: int, width: int, hands: HandsAtFrames, i: int):
  """Frame i's overlay fields: mask (H, W) uint8 0/1 of both hands and forearms OR-ed, lines
  (2, 2, 2) float32 (per hand the two endpoints (u, v) in pixels, masking.hand_line of that hand's
  own mask) and line_valid (2,) bool (hand tracked and its mask in view)."""
  lm = None if hands.landmarks is None else hands.landmarks[i]
  lv = None if hands.landmark_valid is None else hands.landmark_valid[i]
  mask, lines, ok = _overlay(np.asarray(K, np.float32), hands.wrist[i].astype(np.float32),
                             hands.palm[i].astype(np.float32), hands.valid[i],
                             None if lm is None else lm.astype(np.float32), lv,
                             np.asarray(hands.up[i], np.float32), height=int(height),
                             width=int(width))
  return np.asarray(mask, np.uint8), np.asarray(lines, np.float32), np.asarray(ok, bool)
