"""Decodes a built dataset's serialized records (tf.train.Example protos in array_record shards)
into numpy, only the fields a batch reads.

TFDS's generic decoder (`features.deserialize_example_np`) converts every field of a record through
several layers of Python per field; in the loader's threads that Python holds the GIL while the
zlib inflate of the images does not, so it is what limits how far reading scales with threads.
This decoder handles the two kinds of field the datasets of data_pipelines/build.py hold, the same
way TFDS decodes them (checked against it on every record of the test datasets,
tests/test_loader.py):
  fixed-shape numeric Tensor, no encoding:  float_list / int64_list -> np.array(dtype).reshape
                                            (a scalar: a Python number)
  dynamic-shape Tensor, zlib encoding:      '<name>/value' bytes (zlib) + '<name>/shape' int64s
A field of any other kind makes `RecordDecoder.supports` false; the loader then keeps TFDS's.

Fields are named by their flat path ("images/head", "pose_actions"); `decode` returns them nested
as TFDS does ({"images": {"head": ...}, "pose_actions": ...}).
"""

from __future__ import annotations

import zlib

import numpy as np
from tensorflow_datasets.core import example_parser

_Example = example_parser.tf_example_pb2.Example


def _flat_features(features, prefix: str = "") -> dict:
  """{flat path: leaf feature} of a tfds FeaturesDict (nested dicts of features)."""
  out = {}
  for name in features.keys():
    f = features[name]
    path = f"{prefix}{name}"
    if hasattr(f, "keys") and not hasattr(f, "_encoding"):
      out.update(_flat_features(f, path + "/"))
    else:
      out[path] = f
  return out


def _kind(feature) -> str | None:
  """'plain', 'zlib' or None (a feature this decoder does not handle)."""
  enc = getattr(feature, "_encoding", None)
  if enc is None or getattr(feature, "_optional", False):
    return None
  dtype, shape = np.dtype(feature._dtype), feature._shape
  if enc.value == "none" and not feature._encoded_to_bytes and not feature._dynamic_shape \
      and all(isinstance(d, int) for d in shape) and dtype.kind in "fiub":
    return "plain"
  if enc.value == "zlib" and feature._encoded_to_bytes and feature._dynamic_shape \
      and dtype.kind in "iub":
    return "zlib"
  return None


class RecordDecoder:
  """Decodes the fields `paths` of serialized records; `supports` says whether it can."""

  def __init__(self, features, paths):
    flat = _flat_features(features)
    self.fields = []
    self.supports = True
    for path in paths:
      f = flat.get(path)
      kind = _kind(f) if f is not None else None
      if kind is None:
        self.supports = False
        return
      *groups, leaf = path.split("/")
      self.fields.append((path, tuple(groups), leaf, kind, np.dtype(f._dtype), tuple(f._shape)))

  def decode(self, serialized: bytes) -> dict:
    feats = _Example.FromString(serialized).features.feature
    out: dict = {}
    for path, groups, leaf, kind, dtype, shape in self.fields:
      if kind == "plain":
        f = feats[path]
        values = f.float_list.value if f.HasField("float_list") else f.int64_list.value
        value = np.array(values, dtype=dtype).reshape(shape)
        if not shape:
          value = value.item()  # a scalar comes out as a Python number, as from TFDS
      else:
        raw = zlib.decompress(feats[path + "/value"].bytes_list.value[0])
        value = np.frombuffer(raw, dtype).reshape(tuple(feats[path + "/shape"].int64_list.value))
      d = out
      for g in groups:
        d = d.setdefault(g, {})
      d[leaf] = value
    return out
