"""The ALOHA episode writer: frames deflated in a thread pool are the file HDF5's filter writes."""

from concurrent import futures

import h5py
import numpy as np
import pytest

from data_pipelines.aloha import hdf5_writer

HEAD_HW, WRIST_HW = (12, 16), (6, 8)


def _write(path, pool, rng):
  w = hdf5_writer.EpisodeWriter(path, head_hw=HEAD_HW, wrist_hw=WRIST_HW, compression=4, pool=pool)
  for chunk in range(2):  # two appends: the second lands after the first's chunks
    n = 5 + chunk
    # Smooth images with some noise, so they compress but not to nothing.
    base = np.linspace(0, 200, n * WRIST_HW[0] * WRIST_HW[1] * 3).reshape(n, *WRIST_HW, 3)
    wrist = (base + rng.integers(0, 20, base.shape)).astype(np.uint8)
    q = rng.normal(size=(n, 14)).astype(np.float32)
    w.append_steps(qpos=q, qvel=q, action=q, timestamp_ns=np.arange(n, dtype=np.int64),
                   left_wrist=wrist, right_wrist=wrist[::-1])
    w.append_head(rng.integers(0, 255, (3, *HEAD_HW, 3), np.uint8), np.arange(3, dtype=np.int64))
  w.close(dict(task="bowl"))


def test_pooled_compression_stores_what_hdf5s_own_filter_stores(tmp_path):
  with futures.ThreadPoolExecutor(4) as pool:
    _write(tmp_path / "pooled.hdf5", pool, np.random.default_rng(0))
  _write(tmp_path / "plain.hdf5", None, np.random.default_rng(0))
  with h5py.File(tmp_path / "pooled.hdf5") as a, h5py.File(tmp_path / "plain.hdf5") as b:
    for key in hdf5_writer.IMAGE_KEYS:
      da, db = a[f"observations/images/{key}"], b[f"observations/images/{key}"]
      assert da.compression == "gzip" and da.compression_opts == 4 and da.chunks == db.chunks
      np.testing.assert_array_equal(da[:], db[:])
      assert da.shape[0] in (6, 11)
      # The stored chunks are byte for byte what HDF5's deflate filter wrote.
      for i in (0, da.shape[0] - 1):
        origin = (i, 0, 0, 0)
        assert da.id.read_direct_chunk(origin) == db.id.read_direct_chunk(origin)
    np.testing.assert_array_equal(a["observations/qpos"][:], b["observations/qpos"][:])


def test_frames_of_the_wrong_size_name_the_file_and_camera(tmp_path):
  w = hdf5_writer.EpisodeWriter(tmp_path / "e.hdf5", head_hw=HEAD_HW, wrist_hw=WRIST_HW)
  with pytest.raises(ValueError, match=r"e\.hdf5\.tmp: cam_high frames of shape \(6, 8, 3\)"):
    w.append_head(np.zeros((2, *WRIST_HW, 3), np.uint8), np.arange(2))
  w.abort()
  assert not list(tmp_path.iterdir())
