"""Per-episode object choice as per-environment model fields.

All toys share one geom structure and all bowls another (see `objects.py`), so one compiled MJX model
serves every combination. Each template is compiled by MuJoCo itself; the model fields in which the
templates differ (geom sizes and poses, body inertia, and the derived quantities MuJoCo computes from
them, such as `dof_invweight0`) are stacked into tables. An environment's model is the shared model
with its rows of those tables swapped in (`apply`), which keeps MuJoCo's own derived values exact
instead of recomputing them in JAX.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from egomimic_jax.sim import objects, scene

# Fields that may vary with the object templates. Fields not listed are checked to be equal.
_CANDIDATE_FIELDS = (
    "geom_size", "geom_pos", "geom_quat", "geom_rbound", "geom_aabb", "geom_rgba",
    "body_mass", "body_subtreemass", "body_inertia", "body_ipos", "body_iquat", "body_invweight0",
    "dof_invweight0", "dof_M0", "body_pos", "qpos0", "qpos_spring",
)


@dataclasses.dataclass(frozen=True)
class VariantTables:
  """Stacked per-template values: `toy[f]` is (n_toys, *shape_f), `bowl[f]` is (n_bowls, *shape_f),
  `base[f]` the shared model's value. Only fields that differ in some template are kept."""
  base: dict
  toy: dict
  bowl: dict

  def fields(self):
    return tuple(self.base)


def _field(m: mujoco.MjModel, name: str):
  return np.array(getattr(m, name), dtype=np.float32 if getattr(m, name).dtype.kind == "f" else None)


@functools.lru_cache(maxsize=None)
def bowl_variant_tables() -> VariantTables:
  """Tables of the robot's bowl scene (scene.bowl_model)."""
  return variant_tables(scene.bowl_model)


@functools.lru_cache(maxsize=None)
def variant_tables(model_fn) -> VariantTables:
  """Tables of any scene built as `model_fn(toy, bowl) -> MjModel` (robot or human)."""
  base_m = model_fn(0, 0)
  toys = [model_fn(t, 0) for t in range(len(objects.TOYS))]
  bowls = [model_fn(0, b) for b in range(len(objects.BOWLS))]
  base, toy, bowl = {}, {}, {}
  for f in _CANDIDATE_FIELDS:
    if not hasattr(base_m, f):
      continue
    b0 = _field(base_m, f)
    tv = np.stack([_field(m, f) for m in toys])
    bv = np.stack([_field(m, f) for m in bowls])
    if np.allclose(tv, b0[None]) and np.allclose(bv, b0[None]):
      continue
    # The two families must touch disjoint entries, so that any (toy, bowl) pair is a valid model.
    dt = np.any(~np.isclose(tv, b0[None]), axis=0)
    db = np.any(~np.isclose(bv, b0[None]), axis=0)
    # (The world body's subtree mass is a sum, so additive changes there are exact.)
    if f != "body_subtreemass" and np.any(dt & db):
      raise ValueError(f"toy and bowl templates both change {f} at the same entries")
    base[f], toy[f], bowl[f] = b0, tv, bv
  return VariantTables(base, toy, bowl)


def select(tables: VariantTables, toy: jax.Array, bowl: jax.Array) -> dict:
  """Model fields for one (toy, bowl) choice (scalar int arrays); jit/vmap friendly."""
  out = {}
  for f, b0 in tables.base.items():
    b0 = jnp.asarray(b0)
    out[f] = b0 + (jnp.asarray(tables.toy[f])[toy] - b0) + (jnp.asarray(tables.bowl[f])[bowl] - b0)
  return out


def apply(model, fields: dict):
  """mjx.Model with per-environment `fields` (from `select`, possibly further perturbed)."""
  return model.replace(**{k: v.astype(getattr(model, k).dtype) for k, v in fields.items()})
