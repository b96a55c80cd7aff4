"""Reads robot episodes in the ALOHA HDF5 layout (see hdf5_writer) and validates them.

  /observations/qpos                          (T, 14) float  per arm 6 joints (rad) + gripper (m)
  /observations/qvel                          (T, 14) float
  /observations/timestamp_ns                  (T,)    int    strictly increasing (50 Hz steps)
  /observations/images/cam_high               (Th, H, W, 3) uint8  head camera
  /observations/images/cam_high_timestamp_ns  (Th,)   int    strictly increasing (30 fps)
  /observations/images/cam_left_wrist, cam_right_wrist  (T, h, w, 3) uint8  one frame per step
  /action                                     (T, 14) float  commanded joint targets

Files from ALOHA's own recorder carry no timestamps: there the steps are taken `1 / control_hz`
apart (the `control_hz` attribute, 50 when absent) and the head camera must have one frame per step.
Any other dataset (e.g. /observations/effort) is ignored.

Head frames are matched to steps by the rule "latest frame captured at or before the step": a
policy at step t can only have seen frames from the past, whereas the nearest frame may lie up to
half a frame interval in the future. Steps before the first frame, or whose frame is older than
`max_head_lag_ns`, have head_valid False (a dropped-frame gap, not a small lag).

Every failure is a RecordingError naming the file, the HDF5 path of the field and what was
expected, including files cut short by an interrupted copy (HDF5 reports those as truncated).
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib

import h5py
import numpy as np

from data_pipelines.aloha.rig_calibration import RigCalibration
from data_pipelines.errors import RecordingError
from egomimic_jax.data import robot_pose

QPOS, QVEL, ACTION = "/observations/qpos", "/observations/qvel", "/action"
TIMESTAMP = "/observations/timestamp_ns"
HEAD, HEAD_TIMESTAMP = "/observations/images/cam_high", "/observations/images/cam_high_timestamp_ns"
WRISTS = ("/observations/images/cam_left_wrist", "/observations/images/cam_right_wrist")
IMAGE_KEYS = (HEAD,) + WRISTS
JOINT_DIM = 14
DEFAULT_CONTROL_HZ = 50.0
DEFAULT_MAX_HEAD_LAG_NS = 100_000_000  # 3 frame intervals at 30 fps


@dataclasses.dataclass(frozen=True)
class AlohaEpisode:
  """One validated episode; step axis T (50 Hz), head-frame axis Th.

  Attributes:
    timestamp_ns: (T,) int64 step times (episode clock, ns).
    qpos, qvel, action: (T, 14) float32 measured joints, their velocities, commanded targets.
    head_timestamp_ns: (Th,) int64 head-frame capture times (same clock).
    head_index: (T,) int64 the head frame of each step (latest at or before it; 0 where invalid).
    head_valid: (T,) bool a head frame exists for the step within the lag limit.
    head_hw, wrist_hw: image sizes (H, W) and (h, w).
    attrs: file attributes, JSON strings decoded, numpy scalars as Python values.
    images: HDF5 path (IMAGE_KEYS) -> uint8 frames, or None when read without images (then use
      `read_images`).
  """
  path: pathlib.Path
  timestamp_ns: np.ndarray
  qpos: np.ndarray
  qvel: np.ndarray
  action: np.ndarray
  head_timestamp_ns: np.ndarray
  head_index: np.ndarray
  head_valid: np.ndarray
  head_hw: tuple[int, int]
  wrist_hw: tuple[int, int]
  attrs: dict
  images: dict[str, np.ndarray] | None = None

  @property
  def num_steps(self) -> int:
    return len(self.timestamp_ns)


def match_head_frames(step_ns, head_ns, max_lag_ns: int | None = DEFAULT_MAX_HEAD_LAG_NS):
  """For each step the latest head frame at or before it (see the module docstring).

  Args:
    step_ns: (T,) int step times; head_ns: (Th,) strictly increasing frame times (same clock).
  Returns:
    index (T,) int64 (0 where invalid) and valid (T,) bool.
  """
  step_ns = np.asarray(step_ns, np.int64)
  head_ns = np.asarray(head_ns, np.int64)
  index = np.searchsorted(head_ns, step_ns, side="right") - 1
  valid = index >= 0
  index = np.maximum(index, 0)
  if max_lag_ns is not None:
    valid &= step_ns - head_ns[index] <= max_lag_ns
  return index, valid


def robot_proprio(qpos, calibration: RigCalibration) -> np.ndarray:
  """(T, 14) measured joints -> (T, 20) float32 proprioception (schema.ROBOT_PROPRIO): the 14 joint
  values, then the left and right TCP xyz (m) in the head-camera frame (OpenCV axes)."""
  qpos = np.asarray(qpos, np.float32)
  tcp = robot_pose.tcp_in_camera(qpos, calibration.T_camera_base)
  return np.concatenate([qpos, tcp.reshape(tcp.shape[:-2] + (6,))], -1)


def _open(path: pathlib.Path) -> h5py.File:
  if not path.is_file():
    raise RecordingError(path, "file", "an ALOHA episode HDF5 file")
  try:
    return h5py.File(path, "r")
  except OSError as e:  # h5py reports a cut-short file as "truncated file: eof = ..."
    raise RecordingError(path, "file", "a complete HDF5 file", f"unreadable ({e})") from None


def _dataset(f: h5py.File, path, key: str, required: bool = True) -> h5py.Dataset | None:
  parent, name = key.rsplit("/", 1)
  try:
    group = f[parent or "/"]
    obj = group.get(name)
  except (KeyError, OSError) as e:
    raise RecordingError(path, key, "a dataset", f"its group is unreadable ({e})") from None
  if obj is None:
    if not required:
      return None
    raise RecordingError(path, key, "a dataset",
                         f"no such dataset; {parent or '/'} holds {sorted(group.keys())}")
  if not isinstance(obj, h5py.Dataset):
    raise RecordingError(path, key, "a dataset", f"a {type(obj).__name__}")
  return obj


def _read(ds: h5py.Dataset, path, key: str, sel=()):
  try:
    return ds[sel]
  except (OSError, ValueError, RuntimeError) as e:  # corrupt or missing chunks
    raise RecordingError(path, key, "readable data", f"a read error ({e})") from None


def _check(path, key, ds, shape, kinds: str, what: str):
  """shape: expected dims, None for any. kinds: accepted numpy dtype kinds."""
  if ds.dtype.kind not in kinds or (kinds == "u" and ds.dtype != np.uint8):
    raise RecordingError(path, key, f"{what} dtype", str(ds.dtype))
  if len(ds.shape) != len(shape) or any(s is not None and s != d for s, d in zip(shape, ds.shape)):
    expect = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
    raise RecordingError(path, key, f"shape {expect}", str(ds.shape))


def _increasing(path, key, t: np.ndarray):
  bad = np.flatnonzero(np.diff(t) <= 0)
  if len(bad):
    i = bad[0]
    raise RecordingError(path, key, "strictly increasing timestamps",
                         f"t[{i}] = {t[i]}, t[{i + 1}] = {t[i + 1]}")


def _attrs(f: h5py.File) -> dict:
  out = {}
  for k, v in f.attrs.items():
    if isinstance(v, bytes):
      v = v.decode()
    if isinstance(v, str) and v[:1] in "[{":
      try:
        v = json.loads(v)
      except json.JSONDecodeError:
        pass
    elif isinstance(v, np.generic):
      v = v.item()
    out[k] = v
  return out


def read_episode(path: str | os.PathLike, *, images: bool = True,
                 calibration: RigCalibration | None = None,
                 max_head_lag_ns: int | None = DEFAULT_MAX_HEAD_LAG_NS) -> AlohaEpisode:
  """Reads and validates one episode file.

  Args:
    images: read every frame into memory; False reads only shapes (then `read_images`).
    calibration: when given, the head images must be the size its intrinsics are for.
  Raises:
    RecordingError: a missing, renamed, unreadable (truncated) or misshapen dataset, a wrong dtype,
      non-finite joints, timestamps not strictly increasing, or counts that disagree.
  """
  path = pathlib.Path(path)
  with _open(path) as f:
    attrs = _attrs(f)
    ds = {k: _dataset(f, path, k) for k in (QPOS, QVEL, ACTION) + IMAGE_KEYS}
    T = ds[QPOS].shape[0] if ds[QPOS].ndim else 0
    if T < 1:
      raise RecordingError(path, QPOS, "at least one step", f"shape {ds[QPOS].shape}")
    for k in (QPOS, QVEL, ACTION):  # QVEL and ACTION must have QPOS's count
      _check(path, k, ds[k], (T, JOINT_DIM), "f", "a float")
    for k in WRISTS:
      _check(path, k, ds[k], (T, None, None, 3), "u", "a uint8")
    _check(path, HEAD, ds[HEAD], (None, None, None, 3), "u", "a uint8")
    if ds[HEAD].shape[0] < 1:
      raise RecordingError(path, HEAD, "at least one frame", f"shape {ds[HEAD].shape}")
    wrist_hw = tuple(ds[WRISTS[0]].shape[1:3])
    if tuple(ds[WRISTS[1]].shape[1:3]) != wrist_hw:
      raise RecordingError(path, WRISTS[1], f"the size of {WRISTS[0]} {wrist_hw}",
                           str(ds[WRISTS[1]].shape[1:3]))
    head_hw = tuple(ds[HEAD].shape[1:3])
    if calibration is not None and head_hw != (calibration.height, calibration.width):
      raise RecordingError(path, HEAD, f"{calibration.height} x {calibration.width} frames, the "
                           f"size {calibration.path} calibrates", f"{head_hw[0]} x {head_hw[1]}")

    arrays = {k: _read(ds[k], path, k) for k in (QPOS, QVEL, ACTION)}
    for k in (QPOS, ACTION):
      if not np.all(np.isfinite(arrays[k])):
        row = int(np.flatnonzero(~np.isfinite(arrays[k]).all(-1))[0])
        raise RecordingError(path, k, "finite values", f"non-finite values in row {row}")

    ts = _dataset(f, path, TIMESTAMP, required=False)
    if ts is None:  # ALOHA's own recorder: fixed-rate steps
      hz = attrs.get("control_hz", DEFAULT_CONTROL_HZ)
      try:
        hz = float(hz)
      except (TypeError, ValueError):
        hz = float("nan")
      if not (np.isfinite(hz) and hz > 0):
        raise RecordingError(path, "attrs/control_hz", f"a positive number (Hz) when there is no "
                             f"{TIMESTAMP} dataset", repr(attrs.get("control_hz")))
      step_ns = np.round(np.arange(T) * 1e9 / hz).astype(np.int64)
    else:
      _check(path, TIMESTAMP, ts, (T,), "iu", "an integer (ns)")
      step_ns = _read(ts, path, TIMESTAMP).astype(np.int64)
      _increasing(path, TIMESTAMP, step_ns)
    Th = ds[HEAD].shape[0]
    hts = _dataset(f, path, HEAD_TIMESTAMP, required=False)
    if hts is None:
      if Th != T:
        raise RecordingError(path, HEAD_TIMESTAMP, f"a dataset: {HEAD} has {Th} frames for {T} "
                             "steps, so its frames need their own capture times", "no such dataset")
      head_ns = step_ns
    else:
      _check(path, HEAD_TIMESTAMP, hts, (Th,), "iu", f"one per {HEAD} frame, an integer (ns)")
      head_ns = _read(hts, path, HEAD_TIMESTAMP).astype(np.int64)
      _increasing(path, HEAD_TIMESTAMP, head_ns)

    frames = None
    if images:
      frames = {k: _read(ds[k], path, k) for k in IMAGE_KEYS}
    else:  # the last frame is written last: reading it catches data cut off at the end
      for k in IMAGE_KEYS:
        _read(ds[k], path, k, -1)
  index, valid = match_head_frames(step_ns, head_ns, max_head_lag_ns)
  return AlohaEpisode(path=path, timestamp_ns=step_ns,
                      qpos=arrays[QPOS].astype(np.float32), qvel=arrays[QVEL].astype(np.float32),
                      action=arrays[ACTION].astype(np.float32), head_timestamp_ns=head_ns,
                      head_index=index, head_valid=valid, head_hw=head_hw, wrist_hw=wrist_hw,
                      attrs=attrs, images=frames)


def read_images(path: str | os.PathLike, key: str, sel=slice(None)) -> np.ndarray:
  """Frames `sel` (an index, slice or increasing index array) of image dataset `key` (IMAGE_KEYS)
  of an episode already validated by `read_episode(..., images=False)`: uint8 (n, H, W, 3)."""
  path = pathlib.Path(path)
  with _open(path) as f:
    return _read(_dataset(f, path, key), path, key, sel)
