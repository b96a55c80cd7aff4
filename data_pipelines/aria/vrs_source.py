"""RGB frames and factory calibration from a VRS file, through the optional `aria` extra.

projectaria-tools is imported only here and only when a VRS file is opened, so everything else in
data_pipelines.aria works without it (`pip install -e '.[aria]'` adds it).
"""

from __future__ import annotations

import importlib.util
import os
import pathlib
from typing import Iterable, Iterator

import numpy as np

from data_pipelines.aria.calibration import RGB, CameraCalibration
from data_pipelines.aria.errors import RecordingError


def projectaria_tools_available() -> bool:
  return importlib.util.find_spec("projectaria_tools") is not None


def _data_provider():
  try:
    from projectaria_tools.core import data_provider  # noqa: PLC0415 (optional dependency)
  except ImportError:
    raise ImportError("reading VRS files needs projectaria-tools: pip install -e '.[aria]'") from None
  return data_provider


class VrsRgbSource:
  """camera-rgb frames of a VRS recording.

  Attributes:
    capture_timestamp_ns: (N,) int64 device clock (the clock of MPS tracking_timestamp_us, in ns).
    image_size: (width, height).
    image_path, timestamps_path: the VRS file (both).
  """

  def __init__(self, vrs_path: str | os.PathLike, label: str = RGB):
    self.vrs_path = self.image_path = self.timestamps_path = pathlib.Path(vrs_path)
    if not self.vrs_path.is_file():
      raise RecordingError(self.vrs_path, "file", "an existing VRS file")
    self._provider = _data_provider().create_vrs_data_provider(str(self.vrs_path))
    if self._provider is None:
      raise RecordingError(self.vrs_path, "file", "a VRS file projectaria-tools can open")
    self._stream = self._provider.get_stream_id_from_label(label)
    if self._stream is None:
      raise RecordingError(self.vrs_path, f"stream '{label}'", "an RGB camera stream")
    from projectaria_tools.core.sensor_data import TimeDomain  # noqa: PLC0415
    self.capture_timestamp_ns = np.asarray(
        self._provider.get_timestamps_ns(self._stream, TimeDomain.DEVICE_TIME), np.int64)
    self.label = label
    self.image_size = self.calibration().image_size

  def __len__(self) -> int:
    return len(self.capture_timestamp_ns)

  def frame(self, index: int) -> np.ndarray:
    """(H, W, 3) uint8 RGB frame `index`."""
    image, _ = self._provider.get_image_data_by_index(self._stream, int(index))
    return np.asarray(image.to_numpy_array())

  def frames(self, indices: Iterable[int] | None = None) -> Iterator[tuple[int, np.ndarray]]:
    for i in (range(len(self)) if indices is None else sorted(set(int(i) for i in indices))):
      yield i, self.frame(i)

  def calibration(self) -> CameraCalibration:
    """The factory calibration of the stream's camera, at the recorded image size."""
    calib = self._provider.get_device_calibration().get_camera_calib(self.label)
    size = np.asarray(calib.get_image_size()).ravel()
    radius = calib.get_valid_radius()
    return CameraCalibration(
        label=self.label, model="FisheyeRadTanThinPrism",
        params=np.asarray(calib.get_projection_params(), np.float64).ravel(),
        T_device_camera=np.asarray(calib.get_transform_device_camera().to_matrix(), np.float64),
        image_size=(int(size[0]), int(size[1])), serial_number=calib.get_serial_number(),
        # Older projectaria-tools releases lack these two getters.
        time_offset_s=float(getattr(calib, "get_time_offset_sec_device_camera", lambda: 0.0)()),
        readout_time_s=getattr(calib, "get_readout_time_sec", lambda: None)(),
        valid_radius=None if radius is None else float(radius))
