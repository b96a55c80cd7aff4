"""Groceries: the points logic, computed inside jit from simulator state.

One point for opening the bag ("Open Bag": the handle grasped and held up), one point for each chip
pack that comes to rest inside the bag; a task success (SR) is all three packs in. Each point is a
latch: scored once per episode, whatever happens afterwards (a pack knocked out again, the flap let
go), which is how the paper's evaluators count.

"Handle grasped" needs three things at once: the flap lifted past `open_angle` (nothing but a hand
can lift it), the left arm's TCP within `grasp_dist` of the handle's bar, and the left gripper
closed onto the bar (finger position below `grasp_finger`, i.e. pads nearer than an open hand). A
flap knocked up by a passing arm, or an open hand hovering at the bar, does not count.

"Resting inside" means the pack's center is inside the bag's inner volume (bag frame, below the
walls' top) and the pack is slower than `rest_speed` for `rest_steps` consecutive control steps. A
pack lying on the closed flap is above the walls' top and so is not inside.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from egomimic_jax.sim import grocery_objects as go


@dataclasses.dataclass(frozen=True)
class GroceriesTaskConfig:
  rest_speed: float = 0.05  # m/s
  rest_steps: int = 10  # control steps (0.2 s at 50 Hz)
  open_angle: float = 0.5  # rad of flap lift that counts as held up
  grasp_dist: float = 0.03  # m, left TCP to the handle's bar center
  grasp_finger: float = 0.040  # m, left finger position below this is "closed on something"
  open_steps: int = 5  # consecutive control steps the handle must be held up


@struct.dataclass
class GroceriesTaskState:
  points: jax.Array  # () int32
  opened: jax.Array  # () bool: Open Bag scored
  packed: jax.Array  # (N_PACKS,) bool: pack scored
  open_count: jax.Array  # () int32 consecutive handle-held steps
  in_count: jax.Array  # (N_PACKS,) int32 consecutive resting-inside steps

  @classmethod
  def initial(cls):
    z = jnp.zeros((), jnp.int32)
    return cls(points=z, opened=jnp.zeros((), bool), packed=jnp.zeros((go.N_PACKS,), bool),
               open_count=z, in_count=jnp.zeros((go.N_PACKS,), jnp.int32))

  @property
  def success(self):
    """(...) bool: all packs in (SR)."""
    return jnp.all(self.packed, axis=-1)

  @property
  def n_packed(self):
    """(...) int32."""
    return jnp.sum(self.packed.astype(jnp.int32), axis=-1)


def pack_in_bag(pack_pos, bag_pos, bag: go.Bag = go.BAG):
  """Whether pack centers lie inside the bag's inner volume.

  pack_pos (..., 3) world; bag_pos (3,) world position of the bag frame (the bag never rotates).
  Returns (...) bool."""
  p = pack_pos - bag_pos
  return ((jnp.abs(p[..., 0]) < bag.inner_x) & (jnp.abs(p[..., 1]) < bag.inner_y)
          & (p[..., 2] > 0.0) & (p[..., 2] < bag.height))


def handle_held(cfg: GroceriesTaskConfig, *, flap_angle, handle_pos, tcp_pos, finger):
  """() bool: the left gripper holds the handle up. flap_angle () rad; handle_pos, tcp_pos (3,)
  world (the bar's center, the left arm's TCP); finger () left finger position, m."""
  near = jnp.linalg.norm(tcp_pos - handle_pos) < cfg.grasp_dist
  return (flap_angle > cfg.open_angle) & near & (finger < cfg.grasp_finger)


def update(cfg: GroceriesTaskConfig, s: GroceriesTaskState, *, pack_pos, pack_vel, bag_pos,
           flap_angle, handle_pos, tcp_pos, finger) -> GroceriesTaskState:
  """One control step of the points logic. Per-environment (unbatched) inputs: pack_pos, pack_vel
  (N_PACKS, 3) world; bag_pos (3,); the rest as in `handle_held`."""
  still = jnp.linalg.norm(pack_vel, axis=-1) < cfg.rest_speed
  resting_in = pack_in_bag(pack_pos, bag_pos) & still
  in_count = jnp.where(resting_in, s.in_count + 1, 0)
  packed = s.packed | (in_count >= cfg.rest_steps)
  held = handle_held(cfg, flap_angle=flap_angle, handle_pos=handle_pos, tcp_pos=tcp_pos,
                     finger=finger)
  open_count = jnp.where(held, s.open_count + 1, 0)
  opened = s.opened | (open_count >= cfg.open_steps)
  points = opened.astype(jnp.int32) + jnp.sum(packed.astype(jnp.int32))
  return GroceriesTaskState(points=points, opened=opened, packed=packed, open_count=open_count,
                            in_count=in_count)
