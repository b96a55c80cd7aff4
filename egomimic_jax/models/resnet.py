"""ResNet18 visual encoder (flax.linen), returning the last stage's feature map.

ACT/EgoMimic use the layer4 map (B, H/32, W/32, 512), not the pooled vector: every cell becomes a
transformer token after a 1x1 projection. Layout and submodule names follow torchvision's resnet18
(`conv1`, `bn1`, `layer{i}_{j}/conv1`, `.../downsample_0`) so `torch_import` maps weights by name.

Normalizations:
  "group"      GroupNorm, trainable: for training from scratch at any batch size. Statistics come
               from per-channel sums (`ChannelGroupNorm`), which XLA reduces along the contiguous
               channel axis; the parameters and the result are those of flax's nn.GroupNorm.
  "group_flax" flax's nn.GroupNorm itself (same parameters): the reference, and a benchmark
               variant (it reduces over (H, W, C / G) with the G groups kept in between).
  "frozen_bn"  batch norm with fixed statistics folded into a per-channel affine (DETR's
               FrozenBatchNorm2d): for ImageNet weights. The affine lives in the `frozen` collection,
               not `params`, so optimizers (and decoupled weight decay) never move it; pass it to
               `apply` alongside `params`. Without imported weights it stays the identity.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

FROZEN = "frozen"
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
NORMS = ("group", "group_flax", "frozen_bn")
# torchvision initializes convs with kaiming_normal_(mode="fan_out", nonlinearity="relu").
_conv_init = nn.initializers.variance_scaling(2.0, "fan_out", "normal")


def imagenet_normalize(images, dtype=jnp.float32):
  """(..., 3) uint8 RGB in [0, 255] -> ImageNet-standardized floats of `dtype`."""
  x = images.astype(jnp.float32) / 255.0
  x = (x - jnp.asarray(IMAGENET_MEAN)) / jnp.asarray(IMAGENET_STD)
  return x.astype(dtype)


class ChannelGroupNorm(nn.Module):
  """GroupNorm over (..., C) from per-channel sums: x (B, ..., C) -> same shape, `dtype`.

  Per example, the sums of x and x^2 over the spatial axes are taken per channel (a reduction
  along the contiguous channel axis, one fused pass over x), then summed over each group's
  C / G channels; y = x * a + b with per-(example, channel) a = scale / sqrt(var + eps) and
  b = bias - mean * a. Statistics in float32 (var = E[x^2] - E[x]^2, clipped at 0, as flax's
  fast variance). Parameters `scale` and `bias` (C,) float32, as nn.GroupNorm's.
  """
  num_groups: int
  epsilon: float = 1e-5
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, x):
    c, g = x.shape[-1], self.num_groups
    if c % g:
      raise ValueError(f"GroupNorm: {c} channels do not split into {g} groups")
    scale = self.param("scale", nn.initializers.ones, (c,), jnp.float32)
    bias = self.param("bias", nn.initializers.zeros, (c,), jnp.float32)
    b, axes = x.shape[0], tuple(range(1, x.ndim - 1))
    xf = x.astype(jnp.float32)
    n = math.prod(x.shape[1:-1]) * (c // g)
    s1 = jnp.sum(xf, axes).reshape(b, g, c // g).sum(-1)       # (B, G)
    s2 = jnp.sum(xf * xf, axes).reshape(b, g, c // g).sum(-1)  # (B, G)
    mean = s1 / n
    inv = jax.lax.rsqrt(jnp.maximum(s2 / n - mean * mean, 0.0) + self.epsilon)
    a = jnp.repeat(inv, c // g, axis=-1) * scale                 # (B, C)
    shift = bias - jnp.repeat(mean, c // g, axis=-1) * a
    bshape = (b,) + (1,) * len(axes) + (c,)
    return (xf * a.reshape(bshape) + shift.reshape(bshape)).astype(self.dtype)


class FrozenAffine(nn.Module):
  """y = x * scale + bias per channel, constants in the `frozen` collection (folded batch norm)."""
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, x):
    c = x.shape[-1]
    scale = self.variable(FROZEN, "scale", jnp.ones, (c,), jnp.float32).value
    bias = self.variable(FROZEN, "bias", jnp.zeros, (c,), jnp.float32).value
    return x * scale.astype(self.dtype) + bias.astype(self.dtype)


def _norm(kind: str, groups: int, features: int, dtype, name: str) -> nn.Module:
  # gcd keeps GroupNorm valid at the narrow widths tests use (e.g. 8 channels -> 8 groups).
  if kind == "group":
    return ChannelGroupNorm(num_groups=math.gcd(groups, features), epsilon=1e-5, dtype=dtype,
                            name=name)
  if kind == "group_flax":
    return nn.GroupNorm(num_groups=math.gcd(groups, features), epsilon=1e-5, dtype=dtype, name=name)
  if kind == "frozen_bn":
    return FrozenAffine(dtype=dtype, name=name)
  raise ValueError(f"resnet norm must be one of {NORMS}, got {kind!r}")


def _conv(features, kernel, strides, dtype, name):
  # Explicit symmetric padding (as torch), not "SAME": SAME pads strided convs asymmetrically, which
  # would shift every feature by a pixel relative to torchvision and break imported weights.
  pad = kernel // 2
  return nn.Conv(features, (kernel, kernel), strides=strides, padding=((pad, pad), (pad, pad)),
                 use_bias=False, kernel_init=_conv_init, dtype=dtype, name=name)


class BasicBlock(nn.Module):
  """Two 3x3 convs with a residual; a 1x1 strided projection when the shape changes."""
  features: int
  strides: int = 1
  norm: str = "group"
  groups: int = 32
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, x):
    y = _conv(self.features, 3, self.strides, self.dtype, "conv1")(x)
    y = nn.relu(_norm(self.norm, self.groups, self.features, self.dtype, "bn1")(y))
    y = _conv(self.features, 3, 1, self.dtype, "conv2")(y)
    y = _norm(self.norm, self.groups, self.features, self.dtype, "bn2")(y)
    if self.strides != 1 or x.shape[-1] != self.features:
      x = _conv(self.features, 1, self.strides, self.dtype, "downsample_0")(x)
      x = _norm(self.norm, self.groups, self.features, self.dtype, "downsample_1")(x)
    return nn.relu(x + y)


class ResNet(nn.Module):
  """ResNet with BasicBlocks; the defaults are ResNet18.

  `widths` gives one stage per entry (the first is also the stem width), `blocks` the blocks per
  stage; tests shrink both (e.g. widths (8, 16), blocks (1, 1) -> stride 8). Images are uint8 and
  standardized inside, so callers never need the ImageNet statistics.

  __call__(images (B, H, W, 3) uint8) -> (B, H / 2**(len(widths) + 1), W / ..., widths[-1]),
  spatial sizes rounded up.
  """
  widths: Sequence[int] = (64, 128, 256, 512)
  blocks: Sequence[int] = (2, 2, 2, 2)
  norm: str = "group"
  groups: int = 32
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, images):
    if len(self.widths) != len(self.blocks):
      raise ValueError(f"resnet widths {self.widths} and blocks {self.blocks} differ in length")
    x = imagenet_normalize(images, self.dtype)
    x = _conv(self.widths[0], 7, 2, self.dtype, "conv1")(x)
    x = nn.relu(_norm(self.norm, self.groups, self.widths[0], self.dtype, "bn1")(x))
    x = nn.max_pool(x, (3, 3), strides=(2, 2), padding=((1, 1), (1, 1)))
    for i, (width, n) in enumerate(zip(self.widths, self.blocks)):
      for j in range(n):
        x = BasicBlock(width, strides=2 if i > 0 and j == 0 else 1, norm=self.norm,
                       groups=self.groups, dtype=self.dtype, name=f"layer{i + 1}_{j}")(x)
    return x
