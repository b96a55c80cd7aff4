"""The laundry world (fold a t-shirt) as pure functions over a state pytree, like env.BowlEnv.

The same rig, arms, action layout (14,), control rate, mount perturbation, home noise, blow-up
guard and `reset`/`step`/`observe`/`done` API as the bowl task; the objects are one articulated
shirt (sim/garment.py) and the task logic is sim/laundry_task.py.

Placement. The paper places the shirt anywhere in a 90 cm x 60 cm area, rotated by up to 30
degrees, for an adult shirt on a full-size table. Our rig's arms reach about 0.55 m from their
shoulders and the shirt is child size (43 cm across the sleeves), so the area keeps the paper's
60 cm width and is 42 cm deep: `area_x`/`area_y` bound the whole flat shirt (knobs included) at
every yaw drawn. How it was fitted: first the largest bounds (in 1 cm steps) at which every knob,
the middle of its fold arc and its landing spot are within IK reach of the arm that folds it, for
the shirt at each corner of its center range at yaws -30, 0 and 30 degrees (x from 0.13 m; at
48 cm x 62 cm four of those 192 grasp poses are out of reach); then, in closed-loop
demonstrations, 3 of 3 shirts centered nearer than x = 0.31 m failed a sleeve fold, so the near
edge moved to 0.18 m. (The cause, found later: near the robot no approach leaning toward the fold
line reaches the cuff, and the upright one misses the arc's top; laundry_expert.LEANS now has
candidates that reach there.) The shirt's center then ranges over the area minus the rotated footprint (about
17 cm x 20 cm at yaw 0, 1 cm x 13 cm at 30 degrees).

Colors: each episode's shirt takes one color from a palette, with a small jitter. The "train"
palette is what demonstrations see; the "heldout" palette (disjoint, farther than any jitter) is
the paper's unseen-shirt-color test (`LaundryEnvConfig(shirt_colors="heldout")`).

`reset(rng, layout)`: layout (3,) = shirt center (x, y) m and yaw rad in the world (the evaluation
grid's shirt positions); NaN entries are drawn as without a layout.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from egomimic_jax import geometry
from egomimic_jax.sim import garment, laundry_task, scene
from egomimic_jax.sim.env import SCENE_VARIANTS, BowlEnv, EnvConfig

SHIRT_PALETTES = {
    # Saturated, well separated colors; held-out ones are far (> 0.25 per channel somewhere) from
    # every training color, so the jitter never makes them meet.
    "train": ((0.85, 0.15, 0.15), (0.15, 0.35, 0.85), (0.15, 0.65, 0.25), (0.95, 0.80, 0.15),
              (0.10, 0.10, 0.12), (0.92, 0.92, 0.90), (0.55, 0.25, 0.65), (0.95, 0.50, 0.10)),
    "heldout": ((0.00, 0.75, 0.80), (0.95, 0.45, 0.70), (0.50, 0.40, 0.20)),
}


@dataclasses.dataclass(frozen=True)
class LaundryEnvConfig(EnvConfig):
  episode_s: float = 30.0
  # Where the flat shirt lies (all of it), world frame; see the module docstring.
  area_x: tuple[float, float] = (0.18, 0.60)
  area_y: tuple[float, float] = (-0.30, 0.30)
  max_yaw: float = math.radians(30.0)
  shirt_colors: str = "train"  # "train" | "heldout"
  shirt_color_jitter: float = 0.04
  task: laundry_task.LaundryTaskConfig = laundry_task.LaundryTaskConfig()


@struct.dataclass
class LaundryState:
  data: mjx.Data
  fields: dict  # per-environment model fields (geom_rgba, geom_size, body_pos)
  light: dict  # renderer lighting: dir (3,), diffuse (), ambient ()
  color: jax.Array  # () int32 index into the configured palette
  layout: jax.Array  # (3,) shirt center x, y (m) and yaw (rad) at reset, world
  task: laundry_task.LaundryTaskState
  t: jax.Array  # () int32 control steps since reset
  blowup: jax.Array  # () bool
  ctrl: jax.Array  # (nu,) last control


@functools.lru_cache(maxsize=None)
def laundry_model() -> mujoco.MjModel:
  return mujoco.MjModel.from_xml_string(garment.laundry_xml())


class LaundryEnv(BowlEnv):
  """Static description of the laundry world; methods are pure functions of a LaundryState.
  `step`, the physics and the blow-up guard are BowlEnv's."""

  def __init__(self, cfg: LaundryEnvConfig = LaundryEnvConfig()):
    if cfg.shirt_colors not in SHIRT_PALETTES:
      raise ValueError(f"LaundryEnvConfig.shirt_colors {cfg.shirt_colors!r}: expected one of "
                       f"{sorted(SHIRT_PALETTES)}")
    self.cfg = cfg
    self.shirt = cfg.task.shirt
    self.mj_model = laundry_model() if self.shirt == garment.SHIRT else (
        mujoco.MjModel.from_xml_string(garment.laundry_xml(self.shirt)))
    self._init_world(self.mj_model)
    self._index_arms(self.mj_model)

  def _init_world(self, m: mujoco.MjModel) -> None:
    self.model = mjx.put_model(m)
    self.substeps = int(round(1.0 / (self.cfg.control_hz * m.opt.timestep)))
    name = lambda t, n: mujoco.mj_name2id(m, t, n)
    J, B, G = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_GEOM
    self.shirt_qadr = m.jnt_qposadr[name(J, "shirt")]
    self.shirt_vadr = m.jnt_dofadr[name(J, "shirt")]
    self.flap_qadr = np.array([m.jnt_qposadr[name(J, f"shirt_{f}")] for f in garment.FLAPS])
    self.panel_body = np.array([name(B, f"shirt_{p}") for p in garment.PANELS])
    self.panel_geom = np.array([name(G, p) for p in garment.PANELS])
    self.knob_geom = np.array([name(G, k) for k in garment.KNOBS])
    self.shirt_geoms = np.concatenate([self.panel_geom, self.knob_geom])
    self.table_geom, self.wall_geom = name(G, "table"), name(G, "back_wall")
    self.palette = jnp.asarray(SHIRT_PALETTES[self.cfg.shirt_colors], jnp.float32)
    self.ctrl_lo = jnp.asarray(m.actuator_ctrlrange[:, 0], jnp.float32)
    self.ctrl_hi = jnp.asarray(m.actuator_ctrlrange[:, 1], jnp.float32)
    # Corners of the flat shirt's footprint in its frame, for placement.
    (x0, x1), (y0, y1) = self.shirt.extent
    self.footprint = jnp.array([[x0, y0], [x0, y1], [x1, y0], [x1, y1]], jnp.float32)

  # ---- reset -----------------------------------------------------------------------------------
  def sample_layout(self, rng):
    """(3,) shirt center (x, y) and yaw: yaw uniform in +-max_yaw, then the center uniform where
    the rotated footprint stays inside the area."""
    cfg = self.cfg
    k_yaw, k_xy = jax.random.split(rng)
    yaw = jax.random.uniform(k_yaw, (), minval=-cfg.max_yaw, maxval=cfg.max_yaw)
    lo, hi = self.center_range(yaw)
    xy = jax.random.uniform(k_xy, (2,), minval=lo, maxval=hi)
    return jnp.r_[xy, yaw]

  def center_range(self, yaw):
    """(lo (2,), hi (2,)): where the shirt's center may lie at `yaw` with all of it in the area."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    corners = self.footprint @ jnp.array([[c, s], [-s, c]])  # rotated (4, 2)
    lo = jnp.array([self.cfg.area_x[0], self.cfg.area_y[0]]) - corners.min(0)
    hi = jnp.array([self.cfg.area_x[1], self.cfg.area_y[1]]) - corners.max(0)
    return lo, hi

  def shirt_color(self, rng):
    """(palette index () int32, rgb (3,)): the episode's shirt color from the configured palette,
    jittered per channel by up to `shirt_color_jitter`."""
    k_pick, k_jit = jax.random.split(rng)
    color = jax.random.randint(k_pick, (), 0, self.palette.shape[0])
    j = self.cfg.shirt_color_jitter
    rgb = self.palette[color] + jax.random.uniform(k_jit, (3,), minval=-j, maxval=j)
    return color, jnp.clip(rgb, 0.0, 1.0)

  def reset(self, rng, layout=None) -> LaundryState:
    """A new episode from `rng`; layout (3,) shirt (x, y, yaw) as in the module docstring."""
    cfg = self.cfg
    ks = jax.random.split(rng, 8)
    color, shirt_rgb = self.shirt_color(ks[0])
    table_rgb, wall_rgb, diffuse, ambient = SCENE_VARIANTS[cfg.scene_variant]
    rgba = jnp.asarray(self.mj_model.geom_rgba, jnp.float32)
    rgba = rgba.at[self.table_geom, :3].set(jnp.asarray(table_rgb))
    rgba = rgba.at[self.wall_geom, :3].set(jnp.asarray(wall_rgb))
    rgba = rgba.at[self.shirt_geoms, :3].set(shirt_rgb)
    rgba = rgba.at[self.shirt_geoms, 3].set(1.0)
    rgba = rgba.at[self.table_geom, :3].add(
        jax.random.uniform(ks[1], (3,), minval=-cfg.color_jitter, maxval=cfg.color_jitter))
    # geom_size is fixed here; it travels in the fields because the renderer reads it from them.
    fields = dict(geom_rgba=jnp.clip(rgba, 0.0, 1.0),
                  geom_size=jnp.asarray(self.mj_model.geom_size, jnp.float32))
    light = self._sample_light(ks[2:5], diffuse, ambient)
    pose = self.sample_layout(ks[5])
    if layout is not None:
      layout = jnp.asarray(layout, jnp.float32)
      pose = jnp.where(jnp.isnan(layout), pose, layout)
    qpos = jnp.asarray(self.mj_model.qpos0, jnp.float32)
    quat = jnp.array([jnp.cos(pose[2] / 2), 0.0, 0.0, jnp.sin(pose[2] / 2)])
    qpos = qpos.at[self.shirt_qadr:self.shirt_qadr + 7].set(jnp.r_[pose[:2], 0.0, quat])
    fields, qpos, ctrl, data = self._reset_arms(ks[6], ks[7], fields, qpos)
    return LaundryState(data=data, fields=fields, light=light, color=color, layout=pose,
                        task=laundry_task.LaundryTaskState.initial(), t=jnp.zeros((), jnp.int32),
                        blowup=jnp.zeros((), bool), ctrl=ctrl)

  def _task_update(self, state, data):
    return laundry_task.update(self.cfg.task, state.task, panel_pos=data.geom_xpos[self.panel_geom],
                               panel_rot=data.geom_xmat[self.panel_geom], t=state.t + 1)

  # ---- observations ----------------------------------------------------------------------------
  def observe(self, state: LaundryState) -> dict:
    """Proprioception and the shirt's state (no images: see `sim.cameras` for rendering).

    qpos, qvel (14,); shirt_pose (7,) world pos + quat of the upper half (the root body);
    fold_angles (4,) rad of garment.FLAPS (0 flat, about pi folded); knob_pos (4, 3) world
    (garment.KNOBS); T_world_base (2, 4, 4) per arm.
    """
    d = state.data
    T_base = jnp.stack([geometry.make_T(d.xmat[self.base_body[a]], d.xpos[self.base_body[a]])
                        for a in scene.ARMS])
    return dict(qpos=d.qpos[self.qadr14], qvel=d.qvel[self.vadr14],
                shirt_pose=d.qpos[self.shirt_qadr:self.shirt_qadr + 7],
                fold_angles=d.qpos[self.flap_qadr], knob_pos=d.geom_xpos[self.knob_geom],
                T_world_base=T_base)


@functools.lru_cache(maxsize=None)
def make(cfg: LaundryEnvConfig = LaundryEnvConfig()) -> LaundryEnv:
  return LaundryEnv(cfg)
