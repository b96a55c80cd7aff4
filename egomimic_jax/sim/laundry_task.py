"""Laundry (fold a t-shirt): the stages, detected inside jit from the garment's panel poses.

Stages, in order, one point each: (1) the right sleeve lies folded over the body, (2) the left
sleeve lies folded over the body, (3) the lower body half lies folded onto the upper half (both of
its panels), with the sleeves still folded inside. Success is all three.

"Lies folded over" a panel: the flap is turned over (its normal against the upper half's), its
center is inside the upper half's footprint, and it lies low (not held up in the air); held for
`rest_steps` consecutive control steps. A stage counts only after the one before it (folding the
left sleeve first scores nothing until the right one is folded too), and once scored it stays.
The upper half itself must lie right side up on the table.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from egomimic_jax.sim import garment

NUM_STAGES = 3
# Panel order of the inputs (garment.PANELS): top, sleeve_r, sleeve_l, bottom_r, bottom_l.
TOP, SLEEVE_R, SLEEVE_L, BOTTOM_R, BOTTOM_L = range(5)


@dataclasses.dataclass(frozen=True)
class LaundryTaskConfig:
  folded_cos: float = 0.85  # flap normal . upper-half normal below -this counts as turned over
  lie_height: float = 0.02  # flap center at most this far above the upper half's plane, m
  margin: float = 0.01  # flap center may lie this far outside the upper half's footprint, m
  upright_cos: float = 0.8  # upper half's normal . world z above this
  rest_steps: int = 10  # control steps (0.2 s at 50 Hz)
  shirt: garment.Shirt = garment.SHIRT


@struct.dataclass
class LaundryTaskState:
  points: jax.Array  # () int32, stages scored (0..3)
  count: jax.Array  # (3,) int32 consecutive steps each stage's condition held
  stage_t: jax.Array  # (3,) int32 control step each stage was scored (-1: not yet)

  @classmethod
  def initial(cls):
    return cls(points=jnp.zeros((), jnp.int32), count=jnp.zeros((NUM_STAGES,), jnp.int32),
               stage_t=jnp.full((NUM_STAGES,), -1, jnp.int32))

  @property
  def success(self):
    return self.points >= NUM_STAGES


def folded_over(cfg: LaundryTaskConfig, panel_pos, panel_rot):
  """Which flaps lie folded over the upper half. panel_pos (5, 3) world centers of the panel
  boxes, panel_rot (5, 3, 3) world-from-panel (garment.PANELS order). Returns (4,) bool for
  sleeve_r, sleeve_l, bottom_r, bottom_l."""
  sh = cfg.shirt
  R_top = panel_rot[TOP]
  n_top = R_top[:, 2]
  # Flap centers in the upper half's box frame (origin at the box center, z along its normal).
  rel = (panel_pos[1:] - panel_pos[TOP]) @ R_top  # (4, 3)
  turned = panel_rot[1:, :, 2] @ n_top < -cfg.folded_cos
  half_x, half_y = sh.top_len / 2 + cfg.margin, sh.width / 2 + cfg.margin
  inside = (jnp.abs(rel[:, 0]) < half_x) & (jnp.abs(rel[:, 1]) < half_y)
  low = (rel[:, 2] > 0.0) & (rel[:, 2] < cfg.lie_height)
  upright = n_top[2] > cfg.upright_cos
  return turned & inside & low & upright


def stage_conditions(cfg: LaundryTaskConfig, panel_pos, panel_rot):
  """(3,) bool: whether each stage's end state holds now (order not applied)."""
  f = folded_over(cfg, panel_pos, panel_rot)
  return jnp.stack([f[0], f[1], f[0] & f[1] & f[2] & f[3]])


def update(cfg: LaundryTaskConfig, s: LaundryTaskState, *, panel_pos, panel_rot,
           t) -> LaundryTaskState:
  """One control step. panel_pos (5, 3), panel_rot (5, 3, 3) as in `folded_over`; t () the
  control step. Unbatched; vmap for a batch."""
  return update_from_conditions(cfg, s, stage_conditions(cfg, panel_pos, panel_rot), t)


def update_from_conditions(cfg: LaundryTaskConfig, s: LaundryTaskState, cond,
                           t) -> LaundryTaskState:
  """One control step from the stage conditions (3,) bool (`stage_conditions`)."""
  count = jnp.where(cond, s.count + 1, 0)
  # Only the next stage in order can be scored; earlier ones stay scored.
  nxt = s.points
  ready = jnp.take(count, jnp.minimum(nxt, NUM_STAGES - 1)) >= cfg.rest_steps
  event = (nxt < NUM_STAGES) & ready
  stage_t = jnp.where(event & (jnp.arange(NUM_STAGES) == nxt), t, s.stage_t)
  return LaundryTaskState(points=s.points + event.astype(jnp.int32), count=count, stage_t=stage_t)
