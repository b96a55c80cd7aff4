"""A per-environment function over (P, E, ...) pytrees, a bounded number of environments at a time.

The rollout's cameras are rendered once per second of simulated time for every policy and
environment. One vmap over all P x E of them is one large program: on a GPU, XLA's compile of the
renderer's per-pixel min-reduction grows with the batch (over 150 s at 1024 environments on one
H100; docs/PERFORMANCE.md, Renderer), while 32 environments at a time compile in seconds and render
as fast. `map_envs` runs a `lax.map` over blocks of environments, vmapped over each block.

Blocks are cut per device: with E sharded over D devices on the mesh's data axis, each leaf
(P, E, ...) is viewed as (P, D, m, c, ...) (every device's E / D environments as m blocks of c),
and the map walks the m axis, so every step keeps all devices busy on their own environments and
nothing moves between devices.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp


def block_size(per_device: int, policies: int, chunk: int) -> int:
  """The largest c dividing `per_device` with policies * c <= chunk (at least 1)."""
  best = 1
  for c in range(1, per_device + 1):
    if per_device % c == 0 and policies * c <= chunk:
      best = c
  return best


def map_envs(f: Callable, tree, chunk: int, shards: int = 1, constrain: Callable | None = None):
  """vmap(vmap(f))(tree) for leaves (P, E, ...), at most about `chunk` environments per device
  at a time (0: all at once).

  shards: devices over which E is split (E must be a multiple); constrain: optional function
  applied to the blocked inputs (m, P, D, c, ...) to pin D to the mesh's data axis.
  Returns f's outputs with leading (P, E).
  """
  p, e = jax.tree.leaves(tree)[0].shape[:2]
  every = jax.vmap(jax.vmap(f))
  if not chunk or p * e <= chunk * shards:
    return every(tree)
  if e % shards:
    raise ValueError(f"map_envs: {e} environments do not split over {shards} devices")
  per_device = e // shards
  c = block_size(per_device, p, chunk)
  m = per_device // c
  if m == 1:
    return every(tree)

  def split(x):  # (P, E, ...) -> (m, P, D, c, ...)
    return jnp.moveaxis(x.reshape((p, shards, m, c) + x.shape[2:]), 2, 0)

  def merge(y):  # (m, P, D, c, ...) -> (P, E, ...)
    return jnp.moveaxis(y, 0, 2).reshape((p, e) + y.shape[4:])

  blocks = jax.tree.map(split, tree)
  if constrain is not None:
    blocks = constrain(blocks)
  out = jax.lax.map(jax.vmap(jax.vmap(jax.vmap(f))), blocks)
  return jax.tree.map(merge, out)
