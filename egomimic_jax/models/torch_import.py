"""torchvision ResNet18 ImageNet weights -> the flax `ResNet` (norm="frozen_bn").

The weights are a local file: a torch state dict saved with `torch.save` (.pth/.pt, needs the
optional torch package, imported only then) or an .npz holding the same key names, which needs
nothing beyond numpy (`np.savez(path, **{k: v.numpy() for k, v in sd.items()})`).

Mapping is by name: flax `layer1_0/conv1/kernel` <- torch `layer1.0.conv1.weight` (OIHW -> HWIO);
each batch norm `{weight, bias, running_mean, running_var}` is folded into the frozen affine
  scale = weight / sqrt(running_var + eps),  bias = bias - running_mean * scale,
which is what the norm computes in eval mode. `fc.*` and `*.num_batches_tracked` are ignored; any
other key left over, missing, or of the wrong shape is an error naming the key.
"""

from __future__ import annotations

import os
from typing import Mapping, Sequence

import flax
import numpy as np

from egomimic_jax.models.resnet import FROZEN

BN_EPS = 1e-5  # torchvision's BatchNorm2d default
_IGNORED_PREFIXES = ("fc.",)
_IGNORED_SUFFIXES = (".num_batches_tracked",)


def load_state_dict(path: str) -> dict[str, np.ndarray]:
  """Reads a torch state dict from .npz (numpy only) or .pth/.pt (lazy torch import)."""
  ext = os.path.splitext(path)[1].lower()
  if ext == ".npz":
    with np.load(path) as f:
      return {k: np.asarray(f[k]) for k in f.files}
  if ext in (".pth", ".pt"):
    try:
      import torch  # pylint: disable=import-outside-toplevel
    except ImportError as e:
      raise ImportError(f"{path}: reading a .pth state dict needs torch; convert it to .npz "
                        "once where torch is installed, or install torch") from e
    sd = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(sd, Mapping):
      raise ValueError(f"{path}: expected a state dict (name -> tensor), got {type(sd).__name__}")
    return {k: v.detach().cpu().numpy() for k, v in sd.items()}
  raise ValueError(f"{path}: unknown weight file type {ext!r}; expected .npz, .pth or .pt")


def _torch_prefix(path: Sequence[str]) -> str:
  # Flax names mirror torchvision with "_" for ".": layer1_0/downsample_1 <-> layer1.0.downsample.1.
  return ".".join(p.replace("_", ".") for p in path)


def _take(sd: dict, used: set, key: str, shape: tuple, source: str) -> np.ndarray:
  if key not in sd:
    raise KeyError(f"{source}: missing key {key!r} (expected shape {shape})")
  value = np.asarray(sd[key], np.float32)
  if value.shape != tuple(shape):
    raise ValueError(f"{source}: key {key!r} has shape {value.shape}, expected {tuple(shape)}")
  used.add(key)
  return value


def resnet_variables(state_dict: Mapping[str, np.ndarray], variables: Mapping, *, eps: float = BN_EPS,
                     source: str = "state dict") -> dict:
  """Fills a ResNet's variables from a torchvision state dict.

  `variables` is the template {'params': ..., 'frozen': ...} of a `ResNet(norm="frozen_bn")` (real
  arrays or `jax.ShapeDtypeStruct`s); the result has the same structure with numpy float32 leaves.
  """
  if FROZEN not in variables:
    raise ValueError("ImageNet weights need the frozen batch-norm encoder (norm='frozen_bn'); this "
                     "template has no 'frozen' collection (a GroupNorm encoder cannot take BN stats)")
  sd, used = dict(state_dict), set()
  params = flax.traverse_util.flatten_dict(flax.core.unfreeze(variables["params"]))
  frozen = flax.traverse_util.flatten_dict(flax.core.unfreeze(variables[FROZEN]))
  new_params, new_frozen = {}, {}
  for path, leaf in params.items():
    if path[-1] != "kernel":
      raise ValueError(f"unexpected trainable leaf {'/'.join(path)} in a frozen-BN ResNet")
    h, w, i, o = leaf.shape
    kernel = _take(sd, used, _torch_prefix(path[:-1]) + ".weight", (o, i, h, w), source)
    new_params[path] = kernel.transpose(2, 3, 1, 0)
  for path in {p[:-1] for p in frozen}:
    prefix, (c,) = _torch_prefix(path), frozen[path + ("scale",)].shape
    weight, bias, mean, var = (_take(sd, used, f"{prefix}.{n}", (c,), source)
                               for n in ("weight", "bias", "running_mean", "running_var"))
    scale = weight / np.sqrt(var + eps)
    new_frozen[path + ("scale",)] = scale
    new_frozen[path + ("bias",)] = bias - mean * scale
  extra = sorted(k for k in sd if k not in used and not k.startswith(_IGNORED_PREFIXES)
                 and not k.endswith(_IGNORED_SUFFIXES))
  if extra:
    raise ValueError(f"{source}: keys with no place in this ResNet (another depth?): {extra[:8]}"
                     f"{' ...' if len(extra) > 8 else ''}")
  return {"params": flax.traverse_util.unflatten_dict(new_params),
          FROZEN: flax.traverse_util.unflatten_dict(new_frozen)}


def load_resnet18(path: str, variables: Mapping, at: Sequence[str] = ("backbone",), *,
                  eps: float = BN_EPS) -> dict:
  """Returns `variables` (a whole model's) with the ResNet subtree at path `at` loaded from `path`.

  `at=()` when `variables` belong to a bare `ResNet`. Other collections and subtrees are kept.
  """
  at = tuple(at)

  def subtree(tree, name):
    for k in at:
      if k not in tree:
        raise KeyError(f"no subtree {'/'.join(at)} in the {name} collection")
      tree = tree[k]
    return tree

  def replace(tree, new):
    if not at:
      return new
    tree = flax.core.unfreeze(tree)
    node = tree
    for k in at[:-1]:
      node = node[k]
    node[at[-1]] = new
    return tree

  template = {c: subtree(variables[c], c) for c in ("params", FROZEN) if c in variables}
  loaded = resnet_variables(load_state_dict(path), template, eps=eps, source=path)
  out = dict(variables)
  for c, new in loaded.items():
    out[c] = replace(variables[c], new)
  return out
