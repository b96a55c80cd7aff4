"""A per-environment switch that vmap keeps lazy: `when(pred, fn, operands, default)`.

The scripted demonstrators decide a phase's waypoints (grasp candidates, their IK) only on the
control step where the previous phase ends. Written per environment, `lax.cond(pred, fn, ...)`
says that, but vmap turns a cond with a batched predicate into a select of both branches: every
environment then pays for the plan at every step (Laundry's next-phase planning was 6 of the
7.4 ms of a demonstration's control step on a CPU).

`when` carries its own vmap rule. Batched, it cuts the batch into gcd(B, devices) groups of
consecutive elements (one group on a single device) and, in each group, gathers the elements whose
predicate holds in passes of ceil(group size / PACK_DIVISOR) (a `lax.while_loop` over passes, as
many as the fullest group needs, none when no element needs fn), runs the vmapped `fn` on each pass
and scatters the results back; every other element keeps its `default`. The values are the
select's. On one device a pass is 2 of 10 environments, 1 of 4, 512 of 4096: at 4096 enough for the
few dozen whose phase ends on a typical step. With the batch sharded over the devices every group
lies on one device, so no environment moves between devices; the count of elements needing `fn`
is reduced across them once per call. Nested vmaps (evaluation's environments x policies) batch
the inner rule's loop, which then runs the most passes any outer element needs.

(A `lax.while_loop` of at most one trip around a plain `fn()` batches lazily too, but XLA hoists a
loop body that does not depend on the loop's carry out of the loop, so it would run at every
step after all: here each pass gathers by the pass index, and the loop sits in a cond.)
"""

from __future__ import annotations

import math
from typing import Any, Callable

import jax
import jax.numpy as jnp


PACK_DIVISOR = 8  # a batched `when` runs fn on ceil(group size / PACK_DIVISOR) elements of every
# group per pass, the batch being cut into gcd(B, jax.device_count()) groups packed on their own


def _zeros_like_out(fn, operands):
  return jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(fn, operands))


def when(pred: jax.Array, fn: Callable[[Any], Any], operands: Any, default: Any = None) -> Any:
  """fn(operands) where the scalar bool `pred` holds, else `default` (a pytree of the output's
  structure, shapes and dtypes; None: zeros of them). `fn` must be pure in `operands`: every
  traced value it reads comes in through them (closing over another vmapped value is an error)."""
  if default is None:
    default = _zeros_like_out(fn, operands)

  @jax.custom_batching.custom_vmap
  def switch(pred, operands, default):
    return jax.lax.cond(pred, fn, lambda _: default, operands)

  @switch.def_vmap
  def _batched(axis_size, in_batched, pred, operands, default):
    def full(v, batched):
      return v if batched else jnp.broadcast_to(v, (axis_size,) + jnp.shape(v))

    pred, operands, default = (jax.tree.map(full, v, b) for v, b in
                               zip((pred, operands, default), in_batched))
    # Groups of consecutive elements, each packed on its own: with the batch sharded over the
    # devices (or over a mesh axis of some of them), every group lies on one device, so the
    # gathers stay local (and a mesh of explicit axis types accepts them).
    g = math.gcd(axis_size, jax.device_count())
    m = axis_size // g
    k = max(1, -(-m // PACK_DIVISOR))  # elements per group and pass
    n_pass = -(-m // k)
    grouped = lambda v: v.reshape((g, m) + v.shape[1:])
    pred, operands, default = jax.tree.map(grouped, (pred, operands, default))
    take = jax.vmap(lambda v, i: v[jnp.minimum(i, m - 1)])
    put = jax.vmap(lambda o, i, r: o.at[i].set(r, mode="drop"))

    def passes(args):
      pred, operands, default = args
      # Each group's elements that need fn, in order, padded with an index past the group's end.
      need = jax.vmap(lambda p: jnp.nonzero(p, size=n_pass * k, fill_value=m)[0])(pred)
      count = jnp.max(jnp.sum(pred.astype(jnp.int32), axis=1))

      def one_pass(c):
        i, out = c
        idx = jax.lax.dynamic_slice_in_dim(need, i * k, k, axis=1)  # (g, k)
        sub = jax.tree.map(lambda v: take(v, idx).reshape((g * k,) + v.shape[2:]), operands)
        res = jax.tree.map(lambda r: r.reshape((g, k) + r.shape[1:]), jax.vmap(fn)(sub))
        return i + 1, jax.tree.map(lambda o, r: put(o, idx, r), out, res)

      return jax.lax.while_loop(lambda c: c[0] * k < count, one_pass, (jnp.int32(0), default))[1]

    # The passes sit inside a switch on "any element needs fn" (itself a `when`, so an outer vmap
    # keeps it lazy): where a group is one element, the pass no longer depends on the loop's
    # counter and XLA may hoist it out of the loop, but not out of the switch.
    out = when(jnp.any(pred), passes, (pred, operands, default), default)
    out = jax.tree.map(lambda v: v.reshape((axis_size,) + v.shape[2:]), out)
    return out, jax.tree.map(lambda _: True, out)

  return switch(pred, operands, default)
