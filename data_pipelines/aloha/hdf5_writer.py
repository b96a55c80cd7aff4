"""Writes robot episodes in the ALOHA HDF5 layout, as a teleoperation rig records them.

  /observations/qpos             (T, 14) float32  per arm 6 joints (rad) + gripper (finger, m)
  /observations/qvel             (T, 14) float32
  /observations/timestamp_ns     (T,)    int64    time of each 50 Hz step since the episode start
  /observations/images/cam_high  (Th, H, W, 3) uint8   head camera at 30 fps
  /observations/images/cam_high_timestamp_ns (Th,) int64
  /observations/images/cam_left_wrist, cam_right_wrist (T, h, w, 3) uint8 at 50 Hz
  /action                        (T, 14) float32  the commanded joint targets
  attributes: sim, control_hz, head_fps, task, seed, episode, scene (JSON), collection_time_s,
              points, success and anything else given.

An episode is written to `<name>.tmp` and renamed when the file is closed, so a file under its final
name is always complete; an interrupted collection leaves only `.tmp` files, which a rerun replaces.

Images are stored one frame per HDF5 chunk with the standard gzip (deflate) filter, so any HDF5
reader decodes them. With a thread pool given, the frames are deflated in its threads (zlib lets go
of the GIL while it compresses) and the finished chunks written as they are (`write_direct_chunk`):
the same bytes HDF5's own filter would store, without compressing one frame at a time under
h5py's lock. Collection on a many-core machine is otherwise bound by this one core.
"""

from __future__ import annotations

import json
import os
import pathlib
import zlib
from concurrent import futures

import h5py
import numpy as np

from egomimic_jax.atomic_file import write_json_atomic  # noqa: F401  (the collector's calibration)

IMAGE_KEYS = ("cam_high", "cam_left_wrist", "cam_right_wrist")


class EpisodeWriter:
  """Streams one episode: `append_steps` / `append_head` as chunks arrive, then `close(attrs)`."""

  def __init__(self, path, *, head_hw, wrist_hw, compression: int = 4,
               pool: futures.Executor | None = None):
    self.path = pathlib.Path(path)
    self.level, self.pool = int(compression), pool
    self.tmp = self.path.with_name(self.path.name + ".tmp")
    self.f = h5py.File(self.tmp, "w")
    comp = dict(compression="gzip", compression_opts=compression) if compression else {}
    obs = self.f.create_group("observations")
    img = obs.create_group("images")
    vec = lambda g, n, d, dt=np.float32: g.create_dataset(n, (0, d) if d else (0,), dt,
                                                          maxshape=(None, d) if d else (None,))
    self.ds = dict(qpos=vec(obs, "qpos", 14), qvel=vec(obs, "qvel", 14),
                   timestamp_ns=vec(obs, "timestamp_ns", 0, np.int64),
                   action=vec(self.f, "action", 14),
                   cam_high_timestamp_ns=vec(img, "cam_high_timestamp_ns", 0, np.int64))
    for key, hw in (("cam_high", head_hw), ("cam_left_wrist", wrist_hw),
                    ("cam_right_wrist", wrist_hw)):
      self.ds[key] = img.create_dataset(key, (0, *hw, 3), np.uint8, maxshape=(None, *hw, 3),
                                        chunks=(1, *hw, 3), **comp)

  def _append(self, key, arr):
    ds = self.ds[key]
    if arr.shape[1:] != ds.shape[1:]:
      raise ValueError(f"{self.tmp}: {key} frames of shape {arr.shape[1:]}, expected "
                       f"{ds.shape[1:]}")
    n = ds.shape[0]
    ds.resize(n + len(arr), axis=0)
    if key in IMAGE_KEYS and self.level and self.pool is not None:
      packed = self.pool.map(lambda frame: zlib.compress(frame.tobytes(), self.level),
                             arr.astype(np.uint8, copy=False))
      zero = (0,) * (arr.ndim - 1)
      for i, chunk in enumerate(packed):
        ds.id.write_direct_chunk((n + i,) + zero, chunk)
    else:
      ds[n:] = arr

  def append_steps(self, *, qpos, qvel, action, timestamp_ns, left_wrist, right_wrist):
    for k, v in (("qpos", qpos), ("qvel", qvel), ("action", action), ("timestamp_ns", timestamp_ns),
                 ("cam_left_wrist", left_wrist), ("cam_right_wrist", right_wrist)):
      self._append(k, np.asarray(v))

  def append_head(self, frames, timestamp_ns):
    self._append("cam_high", np.asarray(frames))
    self._append("cam_high_timestamp_ns", np.asarray(timestamp_ns))

  def close(self, attrs: dict):
    for k, v in attrs.items():
      self.f.attrs[k] = json.dumps(v) if isinstance(v, (dict, list, tuple)) else v
    self.f.close()
    os.replace(self.tmp, self.path)

  def abort(self):
    self.f.close()
    self.tmp.unlink(missing_ok=True)

