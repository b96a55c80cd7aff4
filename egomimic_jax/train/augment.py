"""Color jitter on the device, per example, from the step's rng (uint8 in, uint8 out).

Factors are drawn per example and per camera: brightness and contrast scale intensity and its spread
around the image mean, saturation blends with the grayscale image, and hue rotates the chroma plane
of YIQ by a small angle (a linear, cheap stand-in for an HSV round trip; exact for small shifts of a
colour wheel, which is all jitter uses). The result is rounded back to uint8 so the model's input
contract (data/schema.py) is the same with and without augmentation.
"""

from __future__ import annotations

import dataclasses
from typing import Mapping

import jax
import jax.numpy as jnp
import numpy as np

# RGB -> YIQ (NTSC); rows are Y, I, Q.
# numpy, not jnp: module import must not touch a device.
_YIQ = np.array([[0.299, 0.587, 0.114], [0.596, -0.274, -0.322], [0.211, -0.523, 0.312]],
                np.float32)
_YIQ_INV = np.linalg.inv(_YIQ).astype(np.float32)
_GRAY = _YIQ[0]


@dataclasses.dataclass(frozen=True)
class JitterConfig:
  """Maximum relative changes (0 turns a component off); robomimic's ColorRandomizer ranges."""
  brightness: float = 0.3
  contrast: float = 0.3
  saturation: float = 0.3
  hue: float = 0.05          # fraction of a full turn of the colour wheel

  @classmethod
  def from_config(cls, c) -> "JitterConfig":
    return cls(**{f.name: getattr(c, f.name) for f in dataclasses.fields(cls) if f.name in c})

  @property
  def active(self) -> bool:
    return any((self.brightness, self.contrast, self.saturation, self.hue))


def _gray(x):
  """(B, H, W, 3) -> (B, H, W) luma, as a fused multiply-add (a dot over 3 channels would be a
  matrix product of a tiny contraction: slow on a GPU)."""
  return x[..., 0] * _GRAY[0] + x[..., 1] * _GRAY[1] + x[..., 2] * _GRAY[2]


def _mix(x, m):
  """(B, H, W, 3) pixels x per-example (B, 3, 3) colour matrices -> (B, H, W, 3), elementwise."""
  m = m[:, None, None]  # (B, 1, 1, 3, 3)
  return jnp.stack([sum(x[..., c] * m[..., d, c] for c in range(3)) for d in range(3)], -1)


def color_jitter(key: jax.Array, images, config: JitterConfig = JitterConfig()):
  """(B, H, W, 3) uint8 -> (B, H, W, 3) uint8 with per-example random colour changes."""
  b = images.shape[0]
  kb, kc, ks, kh = jax.random.split(key, 4)

  def factor(k, amount):
    return jax.random.uniform(k, (b, 1, 1, 1), minval=1 - amount, maxval=1 + amount)

  x = images.astype(jnp.float32) / 255.0
  if config.brightness:
    x = x * factor(kb, config.brightness)
  if config.contrast:
    mean = _gray(x).mean(axis=(1, 2))[:, None, None, None]
    x = mean + (x - mean) * factor(kc, config.contrast)
  if config.saturation:
    gray = _gray(x)[..., None]
    x = gray + (x - gray) * factor(ks, config.saturation)
  if config.hue:
    theta = 2 * jnp.pi * jax.random.uniform(kh, (b,), minval=-config.hue, maxval=config.hue)
    c, s = jnp.cos(theta), jnp.sin(theta)
    one, zero = jnp.ones_like(c), jnp.zeros_like(c)
    rot = jnp.stack([jnp.stack([one, zero, zero], -1), jnp.stack([zero, c, -s], -1),
                     jnp.stack([zero, s, c], -1)], -2)                      # (B, 3, 3) in YIQ
    m = _YIQ_INV @ rot @ _YIQ                                           # (B, 3, 3) in RGB
    x = _mix(x, m)
  return jnp.round(jnp.clip(x, 0.0, 1.0) * 255.0).astype(jnp.uint8)


def augment_batch(key: jax.Array, batch: Mapping, config: JitterConfig) -> dict:
  """Jitters every camera of batch['images'] (each its own key); other entries pass through."""
  if not config.active:
    return dict(batch)
  images = {cam: color_jitter(jax.random.fold_in(key, i), im, config)
            for i, (cam, im) in enumerate(sorted(batch["images"].items()))}
  return {**batch, "images": images}
