"""Tiny Aria recordings on disk for the hand dataset tests (write_mps_recording layout).

Each recording: a 1.6 s synthetic head trajectory (1 kHz), 40 fisheye RGB frames at 30 fps starting
50 ms in (64 x 64, the real Aria RGB calibration rescaled), and hand tracks at 30 Hz whose palms
move on straight lines in the camera frame of the dataset's upright pinhole (so a frame's proprio
is known exactly). The left hand is missing in samples 10-17, both hands in samples 25-28.

Names are picked so that the default 10% validation split (a hash of `mps_<name>_vrs`) holds
exactly the one validation recording.
"""

import json
import os
import pathlib

import numpy as np

from data_pipelines import aria
from data_pipelines.aria import rotations, undistort
from data_pipelines.aria.synthetic import aria_rgb_calibration, head_trajectory
from data_pipelines.episode_dataset import split_of

FIXTURES = pathlib.Path(os.environ.get(
    "EGOMIMIC_ARIA_FIXTURES",
    pathlib.Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "aria_mps_sample"))
T0_US = 5_000_000
SECONDS = 1.6
FRAMES = 40
FRAME_T0_NS = T0_US * 1000 + 50_000_000
FRAME_DT_NS = 33_333_333
HAND_RATE_HZ = 30.0
RGB_SIZE = 64
HW = (12, 16)  # the robot test collection's head size, so both train together
LEFT_MISSING, BOTH_MISSING = range(10, 18), range(25, 29)


def camera():
  return aria_rgb_calibration(RGB_SIZE)


def pinhole():
  return undistort.upright_pinhole(*HW)


def names(n_train: int = 1, n_val: int = 1) -> tuple[list[str], list[str]]:
  train, val = [], []
  for i in range(10_000):
    name = f"rec_{i:04d}"
    (val if split_of(f"mps_{name}_vrs") == "validation" else train).append(name)
    if len(train) >= n_train and len(val) >= n_val:
      return train[:n_train], val[:n_val]
  raise AssertionError("no names for the requested split sizes")


def frame_ns() -> np.ndarray:
  return FRAME_T0_NS + np.arange(FRAMES, dtype=np.int64) * FRAME_DT_NS


def hand_us() -> np.ndarray:
  return T0_US + np.round(np.arange(int(SECONDS * HAND_RATE_HZ)) * 1e6 / HAND_RATE_HZ).astype(np.int64)


def palm_camera(t_us, offset: float = 0.0) -> np.ndarray:
  """(N, 2, 3) palm positions (left, right) in the pinhole camera frame: straight lines in time."""
  s = (np.asarray(t_us) - T0_US)[:, None] * 1e-6
  left = np.concatenate([-0.10 + 0.05 * s, 0.05 + 0.0 * s, 0.40 + offset + 0.1 * s], -1)
  right = np.concatenate([0.10 + 0.0 * s, 0.05 - 0.04 * s, 0.40 + offset + 0.0 * s], -1)
  return np.stack([left, right], 1)


def confidence(n: int) -> np.ndarray:
  c = np.full((n, 2), 0.9)
  c[list(LEFT_MISSING), 0] = -1.0
  c[list(BOTH_MISSING)] = -1.0
  return c


def _device(points_camera: np.ndarray) -> np.ndarray:
  T = undistort.T_device_pinhole(camera(), pinhole())
  return points_camera @ T[:3, :3].T + T[:3, 3]


def _frames(seed: int, n: int = FRAMES) -> np.ndarray:
  rng = np.random.default_rng(seed)
  ramp = np.linspace(0, 200, RGB_SIZE, dtype=np.float64)
  base = np.stack([ramp[None, :] + 0 * ramp[:, None], ramp[:, None] + 0 * ramp[None, :],
                   np.full((RGB_SIZE, RGB_SIZE), 90.0)], -1)
  noise = rng.integers(0, 40, (n, RGB_SIZE, RGB_SIZE, 3))
  return np.clip(base[None] + noise, 0, 255).astype(np.uint8)


def write_recording(root, name: str, seed: int = 0, offset: float = 0.0, landmarks: bool = True,
                    metadata: dict | None = None):
  """One recording (module docstring); `offset` moves both hands away from the camera (m)."""
  t = hand_us()
  palm_cam = palm_camera(t, offset)
  wrist_cam = palm_cam + [0.0, 0.06, 0.03]
  conf = confidence(len(t))
  poses = aria.WristAndPalmPoses(t, conf, _device(wrist_cam), _device(palm_cam))
  results = None
  if landmarks:
    rng = np.random.default_rng(seed)
    lm = palm_cam[:, :, None] + rng.normal(0, 0.02, (len(t), 2, 21, 3))
    lm[:, :, 5], lm[:, :, 20] = wrist_cam, palm_cam
    T_wrist = rotations.make_T(np.broadcast_to(np.eye(3), (len(t), 2, 3, 3)), _device(wrist_cam))
    results = aria.HandTrackingResults(t, conf, _device(lm), T_wrist)
  aria.write_mps_recording(root, name, trajectory=head_trajectory(T0_US, SECONDS),
                           cameras=[camera()], wrist_and_palm=poses, hand_tracking=results,
                           frames_rgb=_frames(seed), capture_timestamp_ns=frame_ns())
  if metadata is not None:
    (pathlib.Path(root) / f"{name}_episode.json").write_text(json.dumps(metadata))


def write_recording_without_hands(root, name: str):
  """A recording whose wrist_and_palm_poses.csv tracks no hand: the rows of the Project Aria
  sample's file (v1) before its first tracked hand, every one confidence -1 with zeros, when the
  fixtures are there; else the same rows written here."""
  sample = FIXTURES / "hand_tracking" / "wrist_and_palm_poses.csv"
  if sample.is_file():
    lines = sample.read_text().splitlines()
    t = aria.read_wrist_and_palm_poses(sample, require_tracked=False).tracking_timestamp_us
    n_missing = int(np.argmax(aria.read_wrist_and_palm_poses(
        sample, require_tracked=False).valid.any(1)))
    t, text = t[:n_missing], "\n".join(lines[:1 + n_missing]) + "\n"
  else:
    t = 148_502_526 + np.arange(60, dtype=np.int64) * 100_000
  n = 5
  layout = aria.write_mps_recording(
      root, name, trajectory=head_trajectory(int(t[0]), 0.5), cameras=[camera()],
      frames_rgb=_frames(7, n), capture_timestamp_ns=t[0] * 1000 + np.arange(n) * FRAME_DT_NS)
  if sample.is_file():
    layout.wrist_and_palm_poses.parent.mkdir(parents=True, exist_ok=True)
    layout.wrist_and_palm_poses.write_text(text)
  else:
    z = np.zeros((len(t), 2, 3))
    aria.write_wrist_and_palm_poses(layout.wrist_and_palm_poses,
                                    aria.WristAndPalmPoses(t, np.full((len(t), 2), -1.0), z, z))
  return layout


METADATA = {"task": "bowl", "collection_time_s": 1.6, "points": 3, "scene": "kitchen"}


def write_folder(root) -> dict:
  """Train recording (landmarks, metadata), validation recording (wrist and palm only, hands
  0.2 m further: other statistics) and one without tracked hands -> their names."""
  root = pathlib.Path(root)
  root.mkdir(parents=True, exist_ok=True)
  (train,), (val,) = names()
  write_recording(root, train, seed=0, landmarks=True, metadata=METADATA)
  write_recording(root, val, seed=1, offset=0.2, landmarks=False)
  write_recording_without_hands(root, "nohands")
  return {"train": train, "validation": val, "nohands": "nohands"}
