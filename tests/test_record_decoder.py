"""record_decoder: the loader's own parsing of dataset records decodes what TFDS's decoder does."""

import numpy as np
import pytest

import robot_collection as rc
from data_pipelines import build
from egomimic_jax.data import loader, record_decoder, schema


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
  root = tmp_path_factory.mktemp("records")
  rc.write_collection(root / "collection", corrupt=False)
  build.build(root / "collection", root / "tfds", "bowl", progress=False)
  return build.dataset_dir(root / "tfds", "bowl")


def _flat(tree, prefix=""):
  out = {}
  for k, v in tree.items():
    if isinstance(v, dict):
      out.update(_flat(v, f"{prefix}{k}/"))
    else:
      out[prefix + k] = v
  return out


def test_every_record_decodes_as_tfds_decodes_it(dataset):
  src = loader.DatasetSource(dataset, schema.ROBOT, 4, prefetch=0, visual_mode="mask_line")
  features = src.data.dataset_info.features
  paths = sorted(_flat(src.data[0]))  # every field the dataset has
  dec = record_decoder.RecordDecoder(features, paths)
  assert dec.supports
  indices = list(range(src.num_records))
  for ours, theirs in zip((dec.decode(r) for r in src._raw.__getitems__(indices)),
                          src.data.__getitems__(indices)):
    a, b = _flat(ours), _flat(theirs)
    assert sorted(a) == sorted(b) == paths
    for k in paths:
      assert type(a[k]) is type(b[k]), k  # noqa: E721 (a scalar is a Python number in both)
      a_k, b_k = np.asarray(a[k]), np.asarray(b[k])
      assert a_k.dtype == b_k.dtype and a_k.shape == b_k.shape, k
      np.testing.assert_array_equal(a_k, b_k, err_msg=k)


def test_the_loader_uses_it_and_its_batches_equal_tfds_decoded_ones(dataset):
  fast = loader.DatasetSource(dataset, schema.ROBOT, 4, prefetch=0, visual_mode="mask_line")
  assert fast._decoder.supports
  slow = loader.DatasetSource(dataset, schema.ROBOT, 4, prefetch=0, visual_mode="mask_line")
  slow._decoder.supports = False  # TFDS's decoder, as for a dataset with other kinds of field
  for step in (0, 3):
    a, b = _flat(fast.get(step)), _flat(slow.get(step))
    assert sorted(a) == sorted(b)
    for k in a:
      np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_a_field_of_another_kind_or_a_missing_one_is_not_supported(dataset):
  features = loader.DatasetSource(dataset, schema.ROBOT, 4, prefetch=0).data.dataset_info.features
  assert not record_decoder.RecordDecoder(features, ["images/head", "no_such_field"]).supports
  assert not record_decoder.RecordDecoder(features, ["images"]).supports  # a group, not a leaf
