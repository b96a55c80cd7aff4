"""DETR-style transformer (as ACT uses it): encoder/decoder layers, sine position embeddings.

Positions are added to queries and keys at every layer, never to values (DETR). `pre_norm=False` is
ACT's post-norm (normalize_before=False): residual then LayerNorm. As in DETR the encoder has a final
LayerNorm only when pre-norm, the decoder always has one. Dropout hits attention weights (per
example, like torch's MultiheadAttention), the feed-forward hidden layer and each residual branch.

Shapes: tokens (B, L, D); key masks (B, Lk) bool, True = attend.
"""

from __future__ import annotations

import math
from typing import Any

import flax.linen as nn
import jax.numpy as jnp
import numpy as np

# DETR initializes every matrix with xavier_uniform.
_dense_init = nn.initializers.xavier_uniform()
_LN_EPS = 1e-5  # torch's LayerNorm default (flax's is 1e-6)


def sine_position_2d(h: int, w: int, dim: int, temperature: float = 10000.0, normalize: bool = True,
                     scale: float = 2 * math.pi) -> np.ndarray:
  """DETR's PositionEmbeddingSine for an h x w feature map -> (h, w, dim) float32.

  The first dim/2 channels encode the row (y), the rest the column (x), each as interleaved sin/cos
  of (index+1) over geometric frequencies; `normalize` rescales indices to (0, scale] so maps of any
  size share one range (ACT: normalize=True).
  """
  if dim % 4:
    raise ValueError(f"2D sine position embedding needs dim divisible by 4, got {dim}")
  n = dim // 2
  y = np.arange(1, h + 1, dtype=np.float32)[:, None].repeat(w, 1)
  x = np.arange(1, w + 1, dtype=np.float32)[None, :].repeat(h, 0)
  if normalize:
    eps = 1e-6
    y = y / (h + eps) * scale
    x = x / (w + eps) * scale
  dim_t = temperature ** (2 * (np.arange(n) // 2) / n)

  def encode(v):
    p = v[..., None] / dim_t
    return np.stack([np.sin(p[..., 0::2]), np.cos(p[..., 1::2])], -1).reshape(h, w, n)

  return np.concatenate([encode(y), encode(x)], -1).astype(np.float32)


def sine_position_1d(n: int, dim: int) -> np.ndarray:
  """The fixed sinusoid table of "Attention is all you need" -> (n, dim) float32 (even dims sin)."""
  pos = np.arange(n, dtype=np.float64)[:, None]
  angle = pos / np.power(10000.0, 2 * (np.arange(dim) // 2) / dim)
  angle[:, 0::2] = np.sin(angle[:, 0::2])
  angle[:, 1::2] = np.cos(angle[:, 1::2])
  return angle.astype(np.float32)


def _with_pos(x, pos):
  return x if pos is None else x + pos.astype(x.dtype)


def _attn_mask(key_mask):
  return None if key_mask is None else key_mask[:, None, None, :]


class Attention(nn.Module):
  """Multi-head attention with dropout on the attention weights."""
  hidden: int
  heads: int
  dropout: float
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, q, k, v, key_mask=None, *, train: bool):
    return nn.MultiHeadDotProductAttention(
        num_heads=self.heads, qkv_features=self.hidden, out_features=self.hidden,
        dropout_rate=self.dropout, broadcast_dropout=False, kernel_init=_dense_init,
        dtype=self.dtype, name="attn")(q, k, v, mask=_attn_mask(key_mask), deterministic=not train)


class FeedForward(nn.Module):
  hidden: int
  ff: int
  dropout: float
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, x, *, train: bool):
    x = nn.relu(nn.Dense(self.ff, kernel_init=_dense_init, dtype=self.dtype, name="linear1")(x))
    x = nn.Dropout(self.dropout)(x, deterministic=not train)
    return nn.Dense(self.hidden, kernel_init=_dense_init, dtype=self.dtype, name="linear2")(x)


class EncoderLayer(nn.Module):
  """Self-attention + feed-forward. (B, L, D) -> (B, L, D)."""
  hidden: int
  heads: int
  ff: int
  dropout: float
  pre_norm: bool = False
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, x, pos=None, key_mask=None, *, train: bool):
    drop = lambda y: nn.Dropout(self.dropout)(y, deterministic=not train)
    norm1 = nn.LayerNorm(epsilon=_LN_EPS, dtype=self.dtype, name="norm1")
    norm2 = nn.LayerNorm(epsilon=_LN_EPS, dtype=self.dtype, name="norm2")
    attn = Attention(self.hidden, self.heads, self.dropout, self.dtype, name="self_attn")
    ffn = FeedForward(self.hidden, self.ff, self.dropout, self.dtype, name="ffn")
    if self.pre_norm:
      y = norm1(x)
      x = x + drop(attn(_with_pos(y, pos), _with_pos(y, pos), y, key_mask, train=train))
      return x + drop(ffn(norm2(x), train=train))
    x = norm1(x + drop(attn(_with_pos(x, pos), _with_pos(x, pos), x, key_mask, train=train)))
    return norm2(x + drop(ffn(x, train=train)))


class DecoderLayer(nn.Module):
  """Self-attention over queries, cross-attention to memory, feed-forward. (B, Q, D) -> (B, Q, D)."""
  hidden: int
  heads: int
  ff: int
  dropout: float
  pre_norm: bool = False
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, x, memory, query_pos=None, pos=None, key_mask=None, *, train: bool):
    drop = lambda y: nn.Dropout(self.dropout)(y, deterministic=not train)
    norms = [nn.LayerNorm(epsilon=_LN_EPS, dtype=self.dtype, name=f"norm{i}") for i in (1, 2, 3)]
    self_attn = Attention(self.hidden, self.heads, self.dropout, self.dtype, name="self_attn")
    cross_attn = Attention(self.hidden, self.heads, self.dropout, self.dtype, name="cross_attn")
    ffn = FeedForward(self.hidden, self.ff, self.dropout, self.dtype, name="ffn")
    mem_k = _with_pos(memory, pos)
    if self.pre_norm:
      y = norms[0](x)
      x = x + drop(self_attn(_with_pos(y, query_pos), _with_pos(y, query_pos), y, train=train))
      y = norms[1](x)
      x = x + drop(cross_attn(_with_pos(y, query_pos), mem_k, memory, key_mask, train=train))
      return x + drop(ffn(norms[2](x), train=train))
    x = norms[0](x + drop(self_attn(_with_pos(x, query_pos), _with_pos(x, query_pos), x, train=train)))
    x = norms[1](x + drop(cross_attn(_with_pos(x, query_pos), mem_k, memory, key_mask, train=train)))
    return norms[2](x + drop(ffn(x, train=train)))


class Encoder(nn.Module):
  """A stack of EncoderLayers (named layer_0, ...). (B, L, D) -> (B, L, D)."""
  layers: int
  hidden: int
  heads: int
  ff: int
  dropout: float
  pre_norm: bool = False
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, x, pos=None, key_mask=None, *, train: bool):
    for i in range(self.layers):
      x = EncoderLayer(self.hidden, self.heads, self.ff, self.dropout, self.pre_norm, self.dtype,
                       name=f"layer_{i}")(x, pos, key_mask, train=train)
    if self.pre_norm:
      x = nn.LayerNorm(epsilon=_LN_EPS, dtype=self.dtype, name="norm")(x)
    return x


class Decoder(nn.Module):
  """A stack of DecoderLayers; returns the LAST layer's output, normalized. (B, Q, D) -> (B, Q, D).

  ACT's public code returned every layer's output and used index 0 (the first layer), leaving the
  other decoder layers without gradient; this decoder is meant to be used as DETR intended.
  """
  layers: int
  hidden: int
  heads: int
  ff: int
  dropout: float
  pre_norm: bool = False
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, x, memory, query_pos=None, pos=None, key_mask=None, *, train: bool):
    for i in range(self.layers):
      x = DecoderLayer(self.hidden, self.heads, self.ff, self.dropout, self.pre_norm, self.dtype,
                       name=f"layer_{i}")(x, memory, query_pos, pos, key_mask, train=train)
    return nn.LayerNorm(epsilon=_LN_EPS, dtype=self.dtype, name="norm")(x)
