"""The training state: everything a step reads and writes, and nothing it does not.

  step       () int32           number of optimizer updates applied so far
  params     pytree float32     the differentiated 'params' collection
  opt_state  pytree             the optimizer's moments and counters
  constants  pytree             variables that travel with the model but are never optimized:
                                the frozen-BN affine ('frozen') and, for MimicPlay's low-level
                                stage, the stage-1 planner's variables ('planner')

The rng is not part of the state: each step derives its key as fold_in(seed_key, step), so a resumed
run reproduces the same randomness from (seed, step) alone.
"""

from __future__ import annotations

from typing import Any

import flax
import jax
import jax.numpy as jnp
import optax


@flax.struct.dataclass
class TrainState:
  step: jax.Array
  params: Any
  opt_state: Any
  constants: Any

  @classmethod
  def create(cls, params, tx: optax.GradientTransformation, constants=None) -> "TrainState":
    return cls(step=jnp.zeros((), jnp.int32), params=params, opt_state=tx.init(params),
               constants=constants if constants is not None else {})

  def variables(self) -> dict:
    """The variables dict `Module.apply` takes: {'params': ..., **constants}."""
    return {"params": self.params, **self.constants}


def split_variables(variables: dict) -> tuple[Any, dict]:
  """Flax variables -> (params, every other collection); only params ever reach the optimizer."""
  variables = dict(variables)
  return variables.pop("params"), variables
