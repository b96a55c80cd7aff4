"""The Groceries world as pure functions over a state pytree, with the API of `env.BowlEnv`:
`reset(rng, layout=None)`, `step(state, action)`, `observe(state)`, `done(state)`.

The rig, the arms, the action layout (14,), the physics substeps and the blow-up guard are the bowl
world's (GroceriesEnv subclasses BowlEnv and shares them); the objects are a bag with a flap and a
handle and three chip packs (sim/grocery_objects.py), the points those of sim/groceries_task.py.

Bag placement: the bag stands at one of `BAG_POSITIONS` (10 fixed table positions, as the paper
evaluates), drawn at random by `reset(rng)` or given by `reset(rng, layout)` as an index () int or
a world (x, y) (2,) float (NaN: drawn). The packs lie flat at random positions and yaws in the right
arm's area, apart from each other.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import xml.etree.ElementTree as ET

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from egomimic_jax import geometry
from egomimic_jax.sim import grocery_objects as go
from egomimic_jax.sim import groceries_task, scene, variants
from egomimic_jax.sim.env import SCENE_VARIANTS, BowlEnv, EnvConfig

# Bag centers (world x, y), m: two rows of five between the arms. Every one keeps the handle within
# the left arm's reach along its whole opening arc (from the bag's right edge to above its left
# wall), the opening within the right arm's reach, and the bag's right wall at least 2 cm clear of
# the packs' area (y < -0.135 with the packs' half length).
BAG_POSITIONS = np.array([(x, y) for x in (0.27, 0.35) for y in (-0.03, 0.0, 0.03, 0.06, 0.09)],
                         np.float32)


@dataclasses.dataclass(frozen=True)
class GroceriesConfig(EnvConfig):
  """The bowl world's settings (rates, perturbations, colors, blow-up guard), with the packs'
  area and the Groceries task in place of the bowl task's."""
  episode_s: float = 30.0
  # Packs' area (world frame) in front of the right arm, for the packs' centers.
  area_x: tuple[float, float] = (0.20, 0.42)
  area_y: tuple[float, float] = (-0.40, -0.19)
  min_separation: float = 0.11  # m between pack centers (a pack is 9 cm long)
  task: groceries_task.GroceriesTaskConfig = groceries_task.GroceriesTaskConfig()


@struct.dataclass
class GroceriesState:
  data: mjx.Data
  fields: dict  # per-environment model fields: body_pos (bag, mounts), geom_rgba, geom_size
  light: dict
  bag_xy: jax.Array  # (2,) world
  task: groceries_task.GroceriesTaskState
  t: jax.Array
  blowup: jax.Array
  ctrl: jax.Array


def grocery_bodies() -> list[ET.Element]:
  """The bag and the packs (their default poses; reset places them)."""
  return [go.bag_element()] + [go.pack_element(i) for i in range(go.N_PACKS)]


def keep_stacked_contacts(root: ET.Element) -> None:
  """Three packs stacked in a bag touch each other, the walls and the flap at once: keep more of
  the nearest box-box pairs than the rig's default 6, or resting contacts would be culled; the
  solver gets the `go.GROCERIES_MAX_CONTACT_POINTS` deepest contacts of each condim group."""
  scene.set_contact_limits(root, max_geom_pairs=10,
                           max_contact_points=go.GROCERIES_MAX_CONTACT_POINTS)


def groceries_xml() -> str:
  root = ET.fromstring(scene.rig_xml(grocery_bodies()))
  keep_stacked_contacts(root)
  return ET.tostring(root, encoding="unicode")


@functools.lru_cache(maxsize=None)
def groceries_model() -> mujoco.MjModel:
  return mujoco.MjModel.from_xml_string(groceries_xml())


class GroceriesEnv(BowlEnv):
  """Static description of the Groceries world; its methods are pure functions of state."""

  def __init__(self, cfg: GroceriesConfig = GroceriesConfig()):
    self.cfg = cfg
    self.mj_model = groceries_model()
    self._init_world(self.mj_model)
    self._index_arms(self.mj_model)
    self.bag_positions = jnp.asarray(BAG_POSITIONS)

  def _init_world(self, m: mujoco.MjModel) -> None:
    self.model = mjx.put_model(m)
    self.substeps = int(round(1.0 / (self.cfg.control_hz * m.opt.timestep)))
    jid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)
    bid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)
    gid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)
    self.bag_body = bid("bag")
    self.flap_qadr = int(m.jnt_qposadr[jid("bag_flap")])
    self.flap_vadr = int(m.jnt_dofadr[jid("bag_flap")])
    self.handle_geom = gid("bag_handle")
    self.pack_qadr = np.array([m.jnt_qposadr[jid(f"pack{i}")] for i in range(go.N_PACKS)])
    self.pack_vadr = np.array([m.jnt_dofadr[jid(f"pack{i}")] for i in range(go.N_PACKS)])
    self.pack_body = np.array([bid(f"pack{i}") for i in range(go.N_PACKS)])
    self.pack_geoms = np.array([gid(f"pack{i}") for i in range(go.N_PACKS)])
    self.bag_geoms = np.array([g for g in range(m.ngeom)
                               if m.geom_bodyid[g] in (self.bag_body, bid("bag_flap"))])
    self.table_geom, self.wall_geom = gid("table"), gid("back_wall")
    self.tcp_site = {a: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{a}/tcp")
                     for a in scene.ARMS}
    self.ctrl_lo = jnp.asarray(m.actuator_ctrlrange[:, 0], jnp.float32)
    self.ctrl_hi = jnp.asarray(m.actuator_ctrlrange[:, 1], jnp.float32)

  # ---- reset -----------------------------------------------------------------------------------
  def _sample_packs(self, rng):
    """(N_PACKS, 2) pack centers in the area, pairwise apart by `min_separation`; (N_PACKS,) yaws."""
    cfg = self.cfg
    k1, k2 = jax.random.split(rng)
    lo = jnp.array([cfg.area_x[0], cfg.area_y[0]])
    hi = jnp.array([cfg.area_x[1], cfg.area_y[1]])
    cand = jax.random.uniform(k1, (64, go.N_PACKS, 2), minval=lo, maxval=hi)
    d = jnp.linalg.norm(cand[:, :, None] - cand[:, None, :], axis=-1)
    d = d + jnp.eye(go.N_PACKS) * 1e3
    ok = jnp.min(d, axis=(1, 2)) > cfg.min_separation
    i = jnp.argmax(ok)  # first valid triple (64 tries fail with negligible probability)
    yaws = jax.random.uniform(k2, (go.N_PACKS,), minval=-math.pi, maxval=math.pi)
    return cand[i], yaws

  def bag_xy_of(self, rng, layout=None):
    """The bag's (2,) world (x, y): drawn among BAG_POSITIONS, or from `layout` (module doc)."""
    drawn = self.bag_positions[jax.random.randint(rng, (), 0, len(BAG_POSITIONS))]
    if layout is None:
      return drawn
    layout = jnp.asarray(layout)
    if jnp.issubdtype(layout.dtype, jnp.integer):
      return self.bag_positions[layout]
    return jnp.where(jnp.isnan(layout), drawn, layout.astype(jnp.float32))

  def reset(self, rng, layout=None) -> GroceriesState:
    cfg = self.cfg
    ks = jax.random.split(rng, 10)
    bag_xy = self.bag_xy_of(ks[0], layout)
    pack_xy, yaws = self._sample_packs(ks[1])
    m = self.mj_model
    rgba = jnp.asarray(m.geom_rgba, jnp.float32)
    table_rgb, wall_rgb, diffuse, ambient = SCENE_VARIANTS[cfg.scene_variant]
    rgba = rgba.at[self.table_geom, :3].set(jnp.asarray(table_rgb))
    rgba = rgba.at[self.wall_geom, :3].set(jnp.asarray(wall_rgb))
    jit_ = jax.random.uniform(ks[2], (2 + go.N_PACKS, 3), minval=-cfg.color_jitter,
                              maxval=cfg.color_jitter)
    rgba = rgba.at[self.bag_geoms, :3].add(jit_[0])
    rgba = rgba.at[self.table_geom, :3].add(jit_[1])
    rgba = rgba.at[self.pack_geoms, :3].add(jit_[2:])
    light = self._sample_light(ks[4:7], diffuse, ambient)
    body_pos = jnp.asarray(m.body_pos, jnp.float32).at[self.bag_body].set(jnp.r_[bag_xy, 0.0])
    qpos = jnp.asarray(m.qpos0, jnp.float32)
    for i in range(go.N_PACKS):
      y = yaws[i]
      qpos = qpos.at[self.pack_qadr[i]:self.pack_qadr[i] + 7].set(
          jnp.r_[pack_xy[i], go.PACK.rest_z + 1e-3, jnp.cos(y / 2), 0.0, 0.0, jnp.sin(y / 2)])
    qpos = qpos.at[self.flap_qadr].set(0.0)
    # geom_size is fixed here; it travels in the fields because the renderer reads it from them.
    fields = dict(geom_rgba=jnp.clip(rgba, 0.0, 1.0),
                  geom_size=jnp.asarray(m.geom_size, jnp.float32))
    fields, qpos, ctrl, data = self._reset_arms(ks[3], ks[8], fields, qpos, body_pos=body_pos)
    return GroceriesState(data=data, fields=fields, light=light, bag_xy=bag_xy,
                          task=groceries_task.GroceriesTaskState.initial(),
                          t=jnp.zeros((), jnp.int32), blowup=jnp.zeros((), bool), ctrl=ctrl)

  # ---- task ------------------------------------------------------------------------------------
  def _task_update(self, state, data):
    return groceries_task.update(
        self.cfg.task, state.task, pack_pos=data.xpos[self.pack_body],
        pack_vel=jnp.stack([data.qvel[v:v + 3] for v in self.pack_vadr]),
        bag_pos=data.xpos[self.bag_body], flap_angle=data.qpos[self.flap_qadr],
        handle_pos=data.geom_xpos[self.handle_geom], tcp_pos=data.site_xpos[self.tcp_site["left"]],
        finger=data.qpos[self.finger_qadr["left"][0]])

  # ---- observations ----------------------------------------------------------------------------
  def observe(self, state: GroceriesState) -> dict:
    """Proprioception and object state (no images).

    qpos, qvel (14,); pack_pose (N_PACKS, 7) world pos + quat; bag_pos (3,) world; flap_angle ()
    rad; T_world_base (2, 4, 4) per arm."""
    d = state.data
    T_base = jnp.stack([geometry.make_T(d.xmat[self.base_body[a]], d.xpos[self.base_body[a]])
                        for a in scene.ARMS])
    pack_pose = jnp.stack([d.qpos[q:q + 7] for q in self.pack_qadr])
    return dict(qpos=d.qpos[self.qadr14], qvel=d.qvel[self.vadr14], pack_pose=pack_pose,
                bag_pos=d.xpos[self.bag_body], flap_angle=d.qpos[self.flap_qadr],
                T_world_base=T_base)


@functools.lru_cache(maxsize=None)
def make(cfg: GroceriesConfig = GroceriesConfig()) -> GroceriesEnv:
  return GroceriesEnv(cfg)
