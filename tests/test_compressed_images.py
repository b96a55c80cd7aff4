"""Images compressed ahead of TFDS (episode_dataset.Compressed): the bytes TFDS's own zlib
encoding stores, taken in place of arrays by the builders' features, in threads and in order."""

import concurrent.futures
import zlib

import numpy as np
import pytest
import tensorflow_datasets as tfds

from data_pipelines import episode_dataset as ed


def _features():
  return ed.accept_compressed(tfds.features.FeaturesDict({
      "images": {"head": ed.zlib_image()}, "mask": ed.zlib_image(None),
      "step": tfds.features.Scalar(dtype=np.int32)}))


def test_compressed_encodes_as_the_array_does():
  rng = np.random.default_rng(0)
  image = rng.integers(0, 255, (6, 8, 3), dtype=np.uint8)
  view = np.asarray(image[:, ::-1])  # not C-contiguous: TFDS stores its C-order bytes
  mask = (rng.random((6, 8)) > 0.5).astype(np.uint8)
  for img in (image, view[:, ::-1]):
    want = _features().encode_example({"images": {"head": img}, "mask": mask, "step": 3})
    got = _features().encode_example({"images": {"head": ed.compress(img)},
                                      "mask": ed.compress(mask), "step": 3})
    assert got == want
  z = ed.compress(image)
  assert z.value == zlib.compress(image.tobytes()) and z.shape == (6, 8, 3)
  assert z.nbytes == len(z.value)


def test_wrong_rank_and_dtype_are_refused():
  with pytest.raises(ValueError, match="head"):
    _features().encode_example({"images": {"head": ed.compress(np.zeros((4, 4), np.uint8))},
                                "mask": np.zeros((4, 4), np.uint8), "step": 0})
  with pytest.raises(TypeError, match="uint8"):
    ed.compress(np.zeros((4, 4), np.float32))


def test_compress_all_keeps_order_in_threads_with_few_in_flight():
  arrays = [np.full((3, 4), i, np.uint8) for i in range(50)]
  made = []

  def lazily(i):
    def make():
      made.append(i)
      return arrays[i]
    return make

  with concurrent.futures.ThreadPoolExecutor(4) as pool:
    got = ed.compress_all((lazily(i) for i in range(50)), pool, ahead=3)
  assert [z.value for z in got] == [zlib.compress(a.tobytes()) for a in arrays]
  assert sorted(made) == list(range(50))
  assert [z.value for z in ed.compress_all(arrays)] == [z.value for z in got]
