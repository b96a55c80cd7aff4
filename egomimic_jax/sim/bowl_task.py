"""Continuous Object-in-Bowl: the points logic, computed inside jit from simulator state.

One point each time the toy comes to rest in the bowl; one point each time the bowl is emptied onto
the table after being picked up. The two events alternate (a latch), so holding the toy in the bowl
or dropping it back in without emptying scores nothing extra.

"At rest" means below a speed threshold for `rest_steps` consecutive control steps. "Emptied" needs
the bowl to have been lifted since it was filled, so a toy bounced out of the bowl by a clumsy grasp
is not a dump.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct


@dataclasses.dataclass(frozen=True)
class BowlTaskConfig:
  rest_speed: float = 0.05  # m/s, toy and bowl
  rest_steps: int = 10  # control steps (0.2 s at 50 Hz)
  bowl_lift_z: float = 0.04  # bowl origin above the table that counts as "picked up", m
  table_z_tol: float = 0.02  # toy origin within this of its resting height counts as "on the table"
  upright_cos: float = 0.85  # bowl z axis . world z above this counts as upright


@struct.dataclass
class BowlTaskState:
  points: jax.Array  # () int32
  filled: jax.Array  # () bool: the last scored event was "toy came to rest in the bowl"
  lifted: jax.Array  # () bool: the bowl was lifted since it was filled
  in_bowl_count: jax.Array  # () int32 consecutive resting-in-bowl steps
  out_count: jax.Array  # () int32 consecutive resting-on-table-outside-bowl steps
  n_filled: jax.Array  # () int32
  n_emptied: jax.Array  # () int32

  @classmethod
  def initial(cls):
    z = jnp.zeros((), jnp.int32)
    f = jnp.zeros((), bool)
    return cls(points=z, filled=f, lifted=f, in_bowl_count=z, out_count=z, n_filled=z, n_emptied=z)


def toy_in_bowl(toy_pos, bowl_pos, bowl_rot, rim_radius, rim_z):
  """Whether the toy's center lies inside the bowl's volume.

  toy_pos (3,), bowl_pos (3,) world; bowl_rot (3, 3) world-from-bowl; rim_radius, rim_z in the bowl
  frame (origin at the bottom's underside). Returns () bool.
  """
  p = bowl_rot.T @ (toy_pos - bowl_pos)
  r = jnp.linalg.norm(p[:2])
  return (r < rim_radius) & (p[2] > 0.0) & (p[2] < rim_z + 0.02)


def update(cfg: BowlTaskConfig, s: BowlTaskState, *, toy_pos, toy_vel, toy_rest_z, bowl_pos,
           bowl_rot, bowl_vel, rim_radius, rim_z) -> BowlTaskState:
  """One control step of the points logic. All inputs are per-environment (unbatched) arrays:
  positions/velocities (3,) world, `bowl_rot` (3, 3), scalars for the toy's resting height and the
  bowl's rim (bowl frame)."""
  toy_still = jnp.linalg.norm(toy_vel) < cfg.rest_speed
  bowl_still = jnp.linalg.norm(bowl_vel) < cfg.rest_speed
  upright = bowl_rot[2, 2] > cfg.upright_cos
  bowl_down = bowl_pos[2] < 0.01
  inside = toy_in_bowl(toy_pos, bowl_pos, bowl_rot, rim_radius, rim_z)
  resting_in = inside & toy_still & bowl_still & upright & bowl_down
  on_table = jnp.abs(toy_pos[2] - toy_rest_z) < cfg.table_z_tol
  resting_out = (~inside) & toy_still & on_table

  in_count = jnp.where(resting_in, s.in_bowl_count + 1, 0)
  out_count = jnp.where(resting_out, s.out_count + 1, 0)
  lifted = s.lifted | (s.filled & (bowl_pos[2] > cfg.bowl_lift_z))

  fill_event = (~s.filled) & (in_count >= cfg.rest_steps)
  empty_event = s.filled & lifted & (out_count >= cfg.rest_steps)
  filled = jnp.where(fill_event, True, jnp.where(empty_event, False, s.filled))
  lifted = jnp.where(fill_event | empty_event, False, lifted)
  return BowlTaskState(
      points=s.points + fill_event.astype(jnp.int32) + empty_event.astype(jnp.int32),
      filled=filled, lifted=lifted, in_bowl_count=in_count, out_count=out_count,
      n_filled=s.n_filled + fill_event.astype(jnp.int32),
      n_emptied=s.n_emptied + empty_event.astype(jnp.int32))
