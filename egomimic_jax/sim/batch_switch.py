"""A per-environment switch that vmap keeps lazy: `when(pred, fn, operands, default)`.

The scripted demonstrators decide a phase's waypoints (grasp candidates, their IK) only on the
control step where the previous phase ends. Written per environment, `lax.cond(pred, fn, ...)`
says that, but vmap turns a cond with a batched predicate into a select of both branches: every
environment then pays for the plan at every step (Laundry's next-phase planning was 95% of the
expert's control step on a CPU).

`when` carries its own vmap rule: batched, it is a cond on "some element's predicate holds"
whose true branch runs the vmapped `fn` and keeps each element's `default` where its own
predicate is false. So `fn` runs once for the whole batch on the steps where some element needs
it and not at all on the others, with the select's values. Nested vmaps (evaluation's
environments x policies) reduce the predicate over each axis in turn. The gain is largest for
small batches (a few environments on a CPU, where most control steps end no phase); at
thousands of environments some element needs the plan at nearly every step. With the batch
sharded over devices, the predicate is reduced across them once per call.

(A `lax.while_loop` of at most one trip batches the same way, but XLA hoists a body that does
not depend on the loop's carry out of the loop, so it would run at every step after all.)
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp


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

    def some(args):
      p, ops, dflt = args
      out = jax.vmap(fn)(ops)
      return jax.tree.map(lambda o, d: jnp.where(p.reshape((-1,) + (1,) * (o.ndim - 1)), o, d),
                          out, dflt)

    out = when(jnp.any(pred), some, (pred, operands, default), default)
    return out, jax.tree.map(lambda _: True, out)

  return switch(pred, operands, default)
