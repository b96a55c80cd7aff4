"""The jit-compiled train step: overlay, augment, loss, gradient, AdamW update; one pure function.

  train_step(state, robot_batch, hand_batch, rng) -> (state, metrics)

A batch that carries "overlay" fields (the loader's overlay_on="device") has its head images masked
and line-drawn first (data/device_overlay.py), then augmented, as the loader's host overlay would
have left them; a batch without them is used as it is.

`rng` is the run's base key; the step's key is fold_in(rng, state.step), so randomness depends on
(seed, step) only and a resumed run draws the same numbers. `hand_batch=None` (robot-only methods)
is a different pytree structure, hence its own compiled specialization whose graph never touches
hand data. The state is donated: its buffers are reused for the new state. Metrics are device scalars;
the caller fetches them at log steps only.

A loss function has the signature
  loss_fn(params, constants, robot_batch, hand_batch, key) -> (loss, metrics)
and is differentiated with respect to `params` only.
"""

from __future__ import annotations

from typing import Callable

import jax
import optax

from egomimic_jax.data import device_overlay
from egomimic_jax.data.schema import HAND, ROBOT
from egomimic_jax.train import augment
from egomimic_jax.train.state import TrainState

LossFn = Callable


def make_step_fn(loss_fn: LossFn, tx: optax.GradientTransformation,
                 jitter: augment.JitterConfig = augment.JitterConfig(),
                 lr_schedule: optax.Schedule | None = None):
  """The pure (not yet jitted) step, so tests can wrap it (e.g. chex.assert_max_traces)."""

  def train_step(state: TrainState, robot_batch, hand_batch, rng):
    key = jax.random.fold_in(rng, state.step)
    k_aug, k_loss = jax.random.split(key)
    robot_batch, hand_batch = device_overlay.apply(robot_batch), device_overlay.apply(hand_batch)
    robot_batch = augment.augment_batch(jax.random.fold_in(k_aug, ROBOT), robot_batch, jitter)
    if hand_batch is not None:
      hand_batch = augment.augment_batch(jax.random.fold_in(k_aug, HAND), hand_batch, jitter)
    (_, metrics), grads = jax.value_and_grad(loss_fn, has_aux=True)(
        state.params, state.constants, robot_batch, hand_batch, k_loss)
    updates, opt_state = tx.update(grads, state.opt_state, state.params)
    params = optax.apply_updates(state.params, updates)
    metrics = {**metrics, "grad_norm": optax.global_norm(grads),
               "param_norm": optax.global_norm(params)}
    if lr_schedule is not None:
      metrics["lr"] = lr_schedule(state.step)
    return state.replace(step=state.step + 1, params=params, opt_state=opt_state), metrics

  return train_step


def jit_step(step_fn, out_sharding: jax.sharding.Sharding | None = None, **jit_kwargs):
  """jax.jit with the state donated; `out_sharding` (e.g. replicated) pins state and metrics.

  Pinning the output keeps the new state's sharding equal to the donated one, so buffers are
  reused and the next call does not recompile for a different input sharding.
  """
  if out_sharding is not None:
    jit_kwargs["out_shardings"] = out_sharding
  return jax.jit(step_fn, donate_argnums=0, **jit_kwargs)
