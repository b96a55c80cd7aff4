"""The bowl-task world as pure functions over a state pytree: `reset(rng)`, `step(state, action)`,
`observe(state)`. Batch with `jax.vmap`, unroll with `jax.lax.scan`; MJX Data stays on the device.

Action (14,): per arm (left, then right) 6 joint position targets (rad) and one gripper target
(finger position in m, 0.021 closed .. 0.057 open), at the 50 Hz control rate; physics substeps
run inside `step`. qpos/qvel observations use the same 14-vector layout (gripper = left finger).

A physical blow-up (non-finite state or runaway velocity) sets `state.blowup`; the environment then
freezes at its last good state instead of propagating NaNs through a batch.

Object placement: `reset(rng)` samples where the bowl and the toy stand; `reset(rng, layout)` puts
them at given table positions (an evaluation grid, egomimic_jax/eval/conditions.py), everything
else (templates, colors, yaws, light, mount) still drawn from `rng`.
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
from egomimic_jax.sim import bowl_task, objects, scene, variants


@dataclasses.dataclass(frozen=True)
class EnvConfig:
  control_hz: float = 50.0
  episode_s: float = 40.0
  # Object placement area (45 cm x 60 cm) in front of the right arm, world frame.
  area_x: tuple[float, float] = (0.17, 0.55)
  area_y: tuple[float, float] = (-0.45, 0.13)
  min_separation: float = 0.05  # gap between the toy and the bowl's rim, m
  base_perturb: float = 0.005  # per-axis uniform perturbation of each arm's mount, m
  color_jitter: float = 0.08  # per-channel uniform jitter of object and table colors
  home_noise: float = 0.03  # rad, initial arm joints
  max_qvel: float = 200.0  # above this the state counts as blown up
  scene_variant: str = "default"  # "default" | "new" (table/background/lighting not seen by robots)
  task: bowl_task.BowlTaskConfig = bowl_task.BowlTaskConfig()

  @property
  def episode_steps(self) -> int:
    return int(round(self.episode_s * self.control_hz))


@struct.dataclass
class EnvState:
  data: mjx.Data
  fields: dict  # per-environment model fields (variants.select + perturbations)
  light: dict  # renderer lighting: dir (3,), diffuse (), ambient ()
  toy: jax.Array  # () int32 toy template
  bowl: jax.Array  # () int32 bowl template
  task: bowl_task.BowlTaskState
  t: jax.Array  # () int32 control steps since reset
  blowup: jax.Array  # () bool
  ctrl: jax.Array  # (nu,) last control


SCENE_VARIANTS = {
    # table rgb, back-wall rgb, light diffuse, ambient
    "default": ((0.62, 0.50, 0.38), (0.80, 0.82, 0.85), 0.6, 0.35),
    "new": ((0.30, 0.36, 0.42), (0.55, 0.42, 0.30), 0.45, 0.45),
}


class BowlEnv:
  """Static description of the world (model, indices); its methods are pure functions of state."""

  def __init__(self, cfg: EnvConfig = EnvConfig()):
    self.cfg = cfg
    self.mj_model = scene.bowl_model(0, 0)
    m = self.mj_model
    self.tables = variants.bowl_variant_tables()
    self._init_world(m)
    self._index_arms(m)

  def _index_arms(self, m: mujoco.MjModel) -> None:
    """qpos/qvel addresses of both arms and their mount and base bodies (any rig_xml scene)."""
    jid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)
    bid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)
    self.arm_qadr = {a: np.array([m.jnt_qposadr[jid(f"{a}/{j}")] for j in scene.ARM_JOINTS])
                     for a in scene.ARMS}
    self.arm_vadr = {a: np.array([m.jnt_dofadr[jid(f"{a}/{j}")] for j in scene.ARM_JOINTS])
                     for a in scene.ARMS}
    self.finger_qadr = {a: np.array([m.jnt_qposadr[jid(f"{a}/{f}")] for f in scene.FINGER_JOINTS])
                        for a in scene.ARMS}
    self.finger_vadr = {a: np.array([m.jnt_dofadr[jid(f"{a}/{f}")] for f in scene.FINGER_JOINTS])
                        for a in scene.ARMS}
    self.qadr14 = np.concatenate([np.r_[self.arm_qadr[a], self.finger_qadr[a][:1]] for a in scene.ARMS])
    self.vadr14 = np.concatenate([np.r_[self.arm_vadr[a], self.finger_vadr[a][:1]] for a in scene.ARMS])
    self.mount_body = {a: bid(f"{a}/mount") for a in scene.ARMS}
    self.base_body = {a: bid(f"{a}/base_link") for a in scene.ARMS}
    self.home_q14 = jnp.asarray(np.concatenate(
        [np.r_[scene.HOME_ARM_QPOS[a], scene.HOME_FINGER] for a in scene.ARMS]), jnp.float32)

  def _init_world(self, m: mujoco.MjModel) -> None:
    """What every bowl-task world has (robot or human scene): objects, table, wall, physics."""
    self.model = mjx.put_model(m)
    self.substeps = int(round(1.0 / (self.cfg.control_hz * m.opt.timestep)))
    jid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)
    bid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)
    gid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)
    self.toy_qadr = m.jnt_qposadr[jid("toy")]
    self.bowl_qadr = m.jnt_qposadr[jid("bowl")]
    self.toy_vadr = m.jnt_dofadr[jid("toy")]
    self.bowl_vadr = m.jnt_dofadr[jid("bowl")]
    self.toy_body, self.bowl_body = bid("toy"), bid("bowl")
    self.table_geom, self.wall_geom = gid("table"), gid("back_wall")
    self.toy_geoms = np.array([gid("toy_sphere"), gid("toy_capsule")])
    self.bowl_geoms = np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] == self.bowl_body])
    # Per-template constants the task and the expert need.
    self.toy_rest_z = jnp.array([t.rest_z for t in objects.TOYS], jnp.float32)
    self.rim_radius = jnp.array([b.rim_radius for b in objects.BOWLS], jnp.float32)
    self.rim_z = jnp.array([b.rim_z for b in objects.BOWLS], jnp.float32)
    self.ctrl_lo = jnp.asarray(m.actuator_ctrlrange[:, 0], jnp.float32)
    self.ctrl_hi = jnp.asarray(m.actuator_ctrlrange[:, 1], jnp.float32)

  # ---- actions ---------------------------------------------------------------------------------
  @staticmethod
  def action_to_ctrl(action):
    """(..., 14) action -> (..., 16) actuator controls (each gripper value drives both fingers)."""
    l, r = action[..., :7], action[..., 7:]
    return jnp.concatenate([l, l[..., 6:7], r, r[..., 6:7]], -1)

  # ---- reset -----------------------------------------------------------------------------------
  def _sample_layout(self, rng, toy, bowl):
    """Bowl and toy (x, y) in the area, apart by at least the configured gap; yaws."""
    cfg = self.cfg
    k1, k2, k3 = jax.random.split(rng, 3)
    lo = jnp.array([cfg.area_x[0], cfg.area_y[0]])
    hi = jnp.array([cfg.area_x[1], cfg.area_y[1]])
    rim = self.rim_radius[bowl] + 0.01
    # The bowl's center keeps its rim inside the area; the toy's center stays inside too.
    cand_b = jax.random.uniform(k1, (32, 2), minval=lo + rim, maxval=hi - rim)
    cand_t = jax.random.uniform(k2, (32, 2), minval=lo + 0.03, maxval=hi - 0.03)
    toy_half = jnp.array([t.half_extent_x for t in objects.TOYS])[toy]
    ok = jnp.linalg.norm(cand_b - cand_t, axis=-1) > rim + toy_half + cfg.min_separation
    i = jnp.argmax(ok)  # first valid pair (32 tries fail with negligible probability)
    yaws = jax.random.uniform(k3, (2,), minval=-math.pi, maxval=math.pi)
    return cand_b[i], cand_t[i], yaws

  @staticmethod
  def _sample_light(ks, diffuse, ambient):
    """Renderer lighting around a scene variant's (keys ks[0..2]): direction, diffuse, ambient."""
    light_dir = jnp.array([0.2, -0.15, -1.0]) + jax.random.uniform(ks[0], (3,), minval=-0.3,
                                                                      maxval=0.3) * jnp.array([1, 1, 0])
    return dict(dir=light_dir / jnp.linalg.norm(light_dir),
                diffuse=diffuse * jax.random.uniform(ks[1], (), minval=0.85, maxval=1.15),
                ambient=ambient * jax.random.uniform(ks[2], (), minval=0.85, maxval=1.15))

  def _reset_scene(self, ks, layout=None):
    """Object templates, colors, light and layout of a new episode (keys ks[0..7]).

    layout: None, or (2, 2) world (x, y) of the bowl's and the toy's centers (m); a NaN entry is
    drawn as without a layout (so one batch can mix placed and sampled episodes). A placement is
    taken as given: eval/conditions.py checks its grids against the area and the gap.
    -> (fields, light, toy, bowl, qpos with the objects placed)."""
    cfg = self.cfg
    toy = jax.random.randint(ks[0], (), 0, len(objects.TOYS))
    bowl = jax.random.randint(ks[1], (), 0, len(objects.BOWLS))
    fields = variants.select(self.tables, toy, bowl)
    # Colors: jitter the object templates' colors and the scene's table/wall.
    table_rgb, wall_rgb, diffuse, ambient = SCENE_VARIANTS[cfg.scene_variant]
    rgba = fields["geom_rgba"]
    rgba = rgba.at[self.table_geom, :3].set(jnp.asarray(table_rgb))
    rgba = rgba.at[self.wall_geom, :3].set(jnp.asarray(wall_rgb))
    jit_ = jax.random.uniform(ks[2], (3, 3), minval=-cfg.color_jitter, maxval=cfg.color_jitter)
    rgba = rgba.at[self.toy_geoms, :3].add(jit_[0])
    rgba = rgba.at[self.bowl_geoms, :3].add(jit_[1])
    rgba = rgba.at[self.table_geom, :3].add(jit_[2])
    fields["geom_rgba"] = jnp.clip(rgba, 0.0, 1.0)
    light = self._sample_light(ks[4:7], diffuse, ambient)
    bowl_xy, toy_xy, yaws = self._sample_layout(ks[7], toy, bowl)
    if layout is not None:
      layout = jnp.asarray(layout, jnp.float32)
      bowl_xy = jnp.where(jnp.isnan(layout[0]), bowl_xy, layout[0])
      toy_xy = jnp.where(jnp.isnan(layout[1]), toy_xy, layout[1])
    qpos = jnp.asarray(self.mj_model.qpos0, jnp.float32)
    yaw_q = lambda y: jnp.array([jnp.cos(y / 2), 0, 0, jnp.sin(y / 2)])
    qpos = qpos.at[self.toy_qadr:self.toy_qadr + 7].set(
        jnp.r_[toy_xy, self.toy_rest_z[toy] + 1e-3, yaw_q(yaws[1])])
    qpos = qpos.at[self.bowl_qadr:self.bowl_qadr + 7].set(jnp.r_[bowl_xy, 1e-3, yaw_q(yaws[0])])
    return fields, light, toy, bowl, qpos

  def _reset_arms(self, k_mount, k_home, fields, qpos, body_pos=None):
    """Both arms at home (with noise) on perturbed mounts, for any rig_xml scene.

    fields: the episode's model fields (`body_pos` is set here); qpos (nq,) with the task's objects
    placed; body_pos (nbody, 3): the episode's body offsets before the mounts move (default the
    model's). -> (fields, qpos, ctrl (16,), mjx.Data after forward)."""
    cfg = self.cfg
    # The paper perturbs the robot while collecting: shift each arm's mount a few mm.
    if body_pos is None:
      body_pos = jnp.asarray(self.mj_model.body_pos, jnp.float32)
    dpos = jax.random.uniform(k_mount, (2, 3), minval=-cfg.base_perturb, maxval=cfg.base_perturb)
    for i, a in enumerate(scene.ARMS):
      body_pos = body_pos.at[self.mount_body[a]].add(dpos[i])
    fields["body_pos"] = body_pos
    q14 = self.home_q14 + jax.random.uniform(k_home, (14,), minval=-cfg.home_noise,
                                             maxval=cfg.home_noise) * jnp.r_[jnp.ones(6), 0, jnp.ones(6), 0]
    qpos = qpos.at[self.qadr14].set(q14)
    for a in scene.ARMS:
      qpos = qpos.at[self.finger_qadr[a]].set(scene.HOME_FINGER)
    model = variants.apply(self.model, fields)
    ctrl = self.action_to_ctrl(q14)
    data = mjx.make_data(model).replace(qpos=qpos, ctrl=ctrl)
    data = mjx.forward(model, data)
    return fields, qpos, ctrl, data

  def reset(self, rng, layout=None) -> EnvState:
    """A new episode from `rng`; layout (2, 2): bowl and toy (x, y) as in `_reset_scene`."""
    ks = jax.random.split(rng, 10)
    fields, light, toy, bowl, qpos = self._reset_scene(ks, layout)
    fields, qpos, ctrl, data = self._reset_arms(ks[3], ks[8], fields, qpos)
    return EnvState(data=data, fields=fields, light=light, toy=toy, bowl=bowl,
                    task=bowl_task.BowlTaskState.initial(), t=jnp.zeros((), jnp.int32),
                    blowup=jnp.zeros((), bool), ctrl=ctrl)

  # ---- step ------------------------------------------------------------------------------------
  def step(self, state: EnvState, action) -> EnvState:
    data = self.controlled(state, action)
    return self._physics(state, data).replace(ctrl=data.ctrl)

  def controlled(self, state: EnvState, action):
    """state.data with the controls of `action` (14,) set, clipped to the actuators' ranges: what
    `step` hands to the physics substeps."""
    ctrl = jnp.clip(self.action_to_ctrl(action), self.ctrl_lo, self.ctrl_hi)
    return state.data.replace(ctrl=ctrl)

  def substep_data(self, state: EnvState, action):
    """Every physics substep `step(state, action)` runs, as one mjx.Data with a leading
    (substeps,) axis on each field, without the blow-up guard: what the solver saw between two
    control steps. Its last entry is `step`'s data wherever the guard does not trip."""
    model = variants.apply(self.model, state.fields)
    data = self.controlled(state, action)
    return jax.lax.scan(lambda d, _: (mjx.step(model, d),) * 2, data, None, length=self.substeps)[1]

  def _physics(self, state: EnvState, data) -> EnvState:
    """`substeps` physics steps from `data` (controls set), the blow-up guard and the task update."""
    model = variants.apply(self.model, state.fields)
    data = jax.lax.fori_loop(0, self.substeps, lambda _, d: mjx.step(model, d), data)
    bad = (~jnp.all(jnp.isfinite(data.qpos)) | ~jnp.all(jnp.isfinite(data.qvel))
           | (jnp.max(jnp.abs(data.qvel)) > self.cfg.max_qvel))
    blowup = state.blowup | bad
    data = jax.tree.map(lambda new, old: jnp.where(blowup, old, new), data, state.data)
    task = self._task_update(state, data)
    task = jax.tree.map(lambda new, old: jnp.where(blowup, old, new), task, state.task)
    return state.replace(data=data, task=task, t=state.t + 1, blowup=blowup)

  def _task_update(self, state, data):
    return bowl_task.update(
        self.cfg.task, state.task,
        toy_pos=data.xpos[self.toy_body], toy_vel=data.qvel[self.toy_vadr:self.toy_vadr + 3],
        toy_rest_z=self.toy_rest_z[state.toy], bowl_pos=data.xpos[self.bowl_body],
        bowl_rot=data.xmat[self.bowl_body], bowl_vel=data.qvel[self.bowl_vadr:self.bowl_vadr + 3],
        rim_radius=self.rim_radius[state.bowl], rim_z=self.rim_z[state.bowl])

  # ---- observations ----------------------------------------------------------------------------
  def observe(self, state: EnvState) -> dict:
    """Proprioception and object state (no images: see `sim.cameras` for rendering).

    qpos, qvel (14,); toy_pose, bowl_pose (7,) world pos + quat; T_world_base (2, 4, 4) per arm.
    """
    d = state.data
    T_base = jnp.stack([geometry.make_T(d.xmat[self.base_body[a]], d.xpos[self.base_body[a]])
                        for a in scene.ARMS])
    return dict(qpos=d.qpos[self.qadr14], qvel=d.qvel[self.vadr14],
                toy_pose=d.qpos[self.toy_qadr:self.toy_qadr + 7],
                bowl_pose=d.qpos[self.bowl_qadr:self.bowl_qadr + 7], T_world_base=T_base)

  def done(self, state: EnvState):
    return state.t >= self.cfg.episode_steps


@functools.lru_cache(maxsize=None)
def make(cfg: EnvConfig = EnvConfig()) -> BowlEnv:
  return BowlEnv(cfg)
