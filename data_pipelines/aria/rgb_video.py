"""RGB frames of a recording without VRS: a video file plus a CSV of per-frame device timestamps.

Layout, beside the MPS folder where the VRS would be:
  <root>/<name>.mp4                   the Aria RGB stream, raw fisheye frames, in capture order
  <root>/<name>_rgb_timestamps.csv    one row per video frame:
      frame_index            int, 0, 1, 2, ... (the frame's position in the video)
      capture_timestamp_ns   int, device clock in ns (the clock of MPS tracking_timestamp_us,
                             x1000), the capture time a VRS record of the frame would carry
  <root>/mps_<name>_vrs/...

The timestamps are what projectaria_tools reports as `capture_timestamp_ns` of camera-rgb records, so a
video recording and a VRS recording produce the same numbers. Frames are RGB uint8 (H, W, 3) in this
API; OpenCV's BGR order stays inside this module.
"""

from __future__ import annotations

import os
import pathlib
from typing import Iterable, Iterator, Sequence

import numpy as np

from data_pipelines.aria import csv_table
from egomimic_jax.atomic_file import temporary_sibling
from data_pipelines.aria.errors import RecordingError

TIMESTAMP_COLUMN = "capture_timestamp_ns"
INDEX_COLUMN = "frame_index"
TIMESTAMPS_SUFFIX = "_rgb_timestamps.csv"


def _cv2():
  """OpenCV, imported on first use (what only reads timestamps, and the robot-only pipelines
  importing this package, need none)."""
  import cv2

  return cv2


def timestamps_path_for(video_path: str | os.PathLike) -> pathlib.Path:
  """<root>/<name>.mp4 -> <root>/<name>_rgb_timestamps.csv."""
  video_path = pathlib.Path(video_path)
  return video_path.with_name(video_path.stem + TIMESTAMPS_SUFFIX)


def read_rgb_timestamps(path: str | os.PathLike) -> np.ndarray:
  """Reads a per-frame timestamps CSV -> (N,) int64 capture_timestamp_ns, strictly increasing."""
  cols = csv_table.read_columns(path, [TIMESTAMP_COLUMN], [INDEX_COLUMN],
                                ints=(TIMESTAMP_COLUMN, INDEX_COLUMN))
  t = cols[TIMESTAMP_COLUMN]
  if INDEX_COLUMN in cols:
    idx = cols[INDEX_COLUMN]
    bad = np.flatnonzero(idx != np.arange(len(idx)))
    if bad.size:
      k = int(bad[0])
      raise RecordingError(path, f"column '{INDEX_COLUMN}' line {k + 2}",
                           "frame indices 0, 1, 2, ... in order", f"{idx[k]} at row {k}")
  csv_table.check_strictly_increasing(path, TIMESTAMP_COLUMN, t)
  return t


def write_rgb_timestamps(path: str | os.PathLike, capture_timestamp_ns: np.ndarray) -> pathlib.Path:
  t = np.asarray(capture_timestamp_ns, np.int64)
  return csv_table.write_columns(path, [(INDEX_COLUMN, np.arange(len(t)), "%d"),
                                        (TIMESTAMP_COLUMN, t, "%d")])


class VideoRgbSource:
  """RGB frames from <name>.mp4 + <name>_rgb_timestamps.csv (OpenCV decoding).

  Attributes:
    capture_timestamp_ns: (N,) int64 device clock.
    image_size: (width, height) of the frames.
    image_path, timestamps_path: the video and the CSV the timestamps came from.
  """

  def __init__(self, video_path: str | os.PathLike, timestamps_path: str | os.PathLike | None = None):
    cv2 = _cv2()
    self.video_path = self.image_path = pathlib.Path(video_path)
    self.timestamps_path = pathlib.Path(timestamps_path or timestamps_path_for(video_path))
    if not self.video_path.is_file():
      raise RecordingError(self.video_path, "file", "an existing RGB video file")
    self.capture_timestamp_ns = read_rgb_timestamps(self.timestamps_path)
    cap = self._open()
    try:
      self.image_size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
                         int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
      count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    finally:
      cap.release()
    # The container's frame count is a header field; a mismatch means the two files disagree.
    if count > 0 and count != len(self.capture_timestamp_ns):
      raise RecordingError(self.timestamps_path, "rows",
                           f"one row per frame of {self.video_path.name} ({count} frames)",
                           f"{len(self.capture_timestamp_ns)} rows")

  def __len__(self) -> int:
    return len(self.capture_timestamp_ns)

  def _open(self):
    cv2 = _cv2()
    cap = cv2.VideoCapture(str(self.video_path))
    if not cap.isOpened():
      raise RecordingError(self.video_path, "file", "a video OpenCV can decode")
    return cap

  def frames(self, indices: Iterable[int] | None = None) -> Iterator[tuple[int, np.ndarray]]:
    """Yields (index, (H, W, 3) uint8 RGB) in increasing index order, decoding sequentially."""
    cv2 = _cv2()
    wanted = None if indices is None else sorted(set(int(i) for i in indices))
    cap = self._open()
    try:
      i, j = 0, 0
      while wanted is None or j < len(wanted):
        ok, bgr = cap.read()
        if not ok:
          if i < len(self):
            raise RecordingError(self.video_path, f"frame {i}",
                                 f"{len(self)} decodable frames (one per timestamp row)")
          return
        if wanted is None or wanted[j] == i:
          yield i, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
          j += wanted is not None
        i += 1
    finally:
      cap.release()

  def frame(self, index: int) -> np.ndarray:
    """One (H, W, 3) uint8 RGB frame."""
    return next(self.frames([index]))[1]


class RgbVideoWriter:
  """Writes a video + timestamps CSV pair; both appear under their final names only on success.

    with RgbVideoWriter(root / f"{name}.mp4") as w:
      for frame, t_ns in ...:
        w.write(frame, t_ns)       # (H, W, 3) uint8 RGB, device-clock ns

  mp4 files use the "mp4v" codec (lossy); pass fourcc="FFV1" with an .mkv/.avi name for lossless.
  """

  def __init__(self, video_path: str | os.PathLike, fps: float = 30.0, fourcc: str = "mp4v",
               timestamps_path: str | os.PathLike | None = None):
    self.video_path = pathlib.Path(video_path)
    self.timestamps_path = pathlib.Path(timestamps_path or timestamps_path_for(video_path))
    self.fps, self.fourcc = float(fps), fourcc
    self._times: list[int] = []
    self._writer = None
    self._size = None

  def __enter__(self):
    self._tmp = temporary_sibling(self.video_path)
    return self

  def write(self, frame_rgb: np.ndarray, capture_timestamp_ns: int) -> None:
    cv2 = _cv2()
    frame_rgb = np.asarray(frame_rgb)
    if frame_rgb.ndim != 3 or frame_rgb.shape[2] != 3 or frame_rgb.dtype != np.uint8:
      raise ValueError(f"frames must be (H, W, 3) uint8, got {frame_rgb.shape} {frame_rgb.dtype}")
    size = (frame_rgb.shape[1], frame_rgb.shape[0])
    if self._writer is None:
      self._writer = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter_fourcc(*self.fourcc),
                                     self.fps, size)
      if not self._writer.isOpened():
        raise RuntimeError(f"OpenCV cannot write {self.fourcc} video to {self.video_path.suffix}")
      self._size = size
    elif size != self._size:
      raise ValueError(f"frame size {size} differs from the first frame's {self._size}")
    if self._times and capture_timestamp_ns <= self._times[-1]:
      raise ValueError(f"timestamps must increase: {capture_timestamp_ns} after {self._times[-1]}")
    self._writer.write(cv2.cvtColor(frame_rgb, cv2.COLOR_RGB2BGR))
    self._times.append(int(capture_timestamp_ns))

  def __exit__(self, exc_type, exc, tb):
    if self._writer is not None:
      self._writer.release()
    try:
      if exc_type is None:
        if not self._times:
          raise ValueError(f"{self.video_path}: no frames were written")
        write_rgb_timestamps(self.timestamps_path, np.asarray(self._times))
        # The video is renamed last: a video under its final name implies complete timestamps.
        os.replace(self._tmp, self.video_path)
    finally:
      if self._tmp.exists():
        self._tmp.unlink()
    return False


def write_rgb_video(video_path: str | os.PathLike, frames_rgb: Sequence[np.ndarray] | np.ndarray,
                    capture_timestamp_ns: Sequence[int] | np.ndarray, fps: float = 30.0,
                    fourcc: str = "mp4v") -> pathlib.Path:
  """Writes (N, H, W, 3) uint8 RGB frames and their (N,) device-clock ns timestamps."""
  if len(frames_rgb) != len(capture_timestamp_ns):
    raise ValueError(f"{len(frames_rgb)} frames but {len(capture_timestamp_ns)} timestamps")
  with RgbVideoWriter(video_path, fps, fourcc) as w:
    for frame, t in zip(frames_rgb, capture_timestamp_ns):
      w.write(frame, int(t))
  return pathlib.Path(video_path)
