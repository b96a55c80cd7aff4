"""The bowl task with the human demonstrator: the same objects, table, task logic and blow-up guard
as the robot's world (env.BowlEnv), with two welded hands (sim/human_scene.py) instead of arms.

Action: a dict
  pos   (2, 3)  pinch-point targets of the left and right hand, world frame, m
  quat  (2, 4)  hand-frame orientation targets (w, x, y, z), world frame
  finger (2,)   thumb/index pad offset from the pinch point per hand, m (FINGER_CLOSED..OPEN)
  elbow (2, 3)  where each forearm heads (masking.elbow_guess from the head), world
at the 120 Hz control rate (2 physics steps of 1/240 s): the mocap targets jump to the commanded
pose each step and the welds pull the hands after them through the contact physics.

Observation (`observe`): hand poses, landmark sites (21 per hand, world) and wrist frames, objects.
The head is not part of the physics: its pose is the expert's (sim/human_expert.py).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from egomimic_jax import geometry
from egomimic_jax.data import masking
from egomimic_jax.sim import bowl_task, human_scene, variants
from egomimic_jax.sim.env import BowlEnv, EnvConfig, EnvState

SIDES = human_scene.SIDES
NUM_LANDMARKS = 21


@dataclasses.dataclass(frozen=True)
class HumanEnvConfig(EnvConfig):
  control_hz: float = 120.0
  episode_s: float = 20.0
  # The person's objects sit a little further left than the robot's (the paper sees a left-right
  # shift between the embodiments' hand positions).
  area_y: tuple[float, float] = (-0.40, 0.18)
  max_qvel: float = 400.0


class HumanEnv(BowlEnv):
  """Static description of the human's world; methods are pure functions of an EnvState."""

  def __init__(self, cfg: HumanEnvConfig = HumanEnvConfig()):
    self.cfg = cfg
    self.mj_model = human_scene.human_model(0, 0)
    m = self.mj_model
    self.tables = variants.variant_tables(human_scene.human_model)
    self._init_world(m)
    if abs(self.substeps * m.opt.timestep * cfg.control_hz - 1) > 1e-6:
      raise ValueError(f"control_hz {cfg.control_hz} is not a whole number of {m.opt.timestep} s "
                       "physics steps")
    name = lambda t, n: mujoco.mj_name2id(m, t, n)
    B, J, S = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_SITE
    self.hand_body = np.array([name(B, f"{s}/hand") for s in SIDES])
    self.mocap_id = np.array([m.body_mocapid[name(B, f"{s}/hand_target")] for s in SIDES])
    self.forearm_mocap = np.array([m.body_mocapid[name(B, f"{s}/forearm")] for s in SIDES])
    lays = [human_scene.landmark_layout(s) for s in SIDES]
    # Wrist and palm-center landmarks in the hand frame (both on the palm body).
    self.wrist_off = jnp.asarray([l[5][1] for l in lays], jnp.float32)
    self.palm_off = jnp.asarray([l[20][1] for l in lays], jnp.float32)
    self.hand_qadr = np.array([m.jnt_qposadr[name(J, f"{s}/hand")] for s in SIDES])
    self.finger_qadr = np.array([[m.jnt_qposadr[name(J, f"{s}/{f}")] for f in ("index", "thumb")]
                                 for s in SIDES])
    self.landmark_site = np.array([[name(S, f"{s}/lm_{i}") for i in range(NUM_LANDMARKS)]
                                   for s in SIDES])
    self.wrist_site = np.array([name(S, f"{s}/wrist") for s in SIDES])
    # Every geom of the hands and forearms (the ground truth of the hand masks).
    self.hand_geoms = np.array([g for g in range(m.ngeom)
                                if m.geom_bodyid[g] in set(self._hand_bodies(m))])
    side_of = lambda g: SIDES.index(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY,
                                                      self._root(m, m.geom_bodyid[g])).split("/")[0])
    self.hand_geom_side = np.array([side_of(g) for g in self.hand_geoms])
    self.rest_pos = jnp.asarray([human_scene.REST_POS[s] for s in SIDES], jnp.float32)

  @staticmethod
  def _root(m, b):
    while m.body_parentid[b] != 0:
      b = m.body_parentid[b]
    return b

  @classmethod
  def _hand_bodies(cls, m):
    out = []
    for b in range(m.nbody):
      root = cls._root(m, b)
      names = [f"{s}/{b}" for s in SIDES for b in ("hand", "forearm")]
      if mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, root) in names:
        out.append(b)
    return out

  @staticmethod
  def action_to_ctrl(finger):
    """(..., 2) pad offsets -> (..., 4) controls: left index, left thumb, right index, right thumb."""
    return jnp.repeat(finger, 2, axis=-1)

  def reset(self, rng, hand_pos=None, hand_quat=None) -> EnvState:
    """A new episode; the hands start at `hand_pos` (2, 3) / `hand_quat` (2, 4) (default: rest,
    identity orientation)."""
    ks = jax.random.split(rng, 10)
    fields, light, toy, bowl, qpos = self._reset_scene(ks)
    pos = self.rest_pos if hand_pos is None else jnp.asarray(hand_pos, jnp.float32)
    quat = (jnp.tile(jnp.array([1.0, 0, 0, 0]), (2, 1)) if hand_quat is None
            else jnp.asarray(hand_quat, jnp.float32))
    for i in range(2):
      qpos = qpos.at[self.hand_qadr[i]:self.hand_qadr[i] + 7].set(jnp.r_[pos[i], quat[i]])
    finger = jnp.full((2,), human_scene.FINGER_OPEN, jnp.float32)
    qpos = qpos.at[self.finger_qadr.ravel()].set(jnp.repeat(finger, 2))
    model = variants.apply(self.model, fields)
    ctrl = self.action_to_ctrl(finger)
    data = mjx.make_data(model)
    data = data.replace(qpos=qpos, ctrl=ctrl, mocap_pos=data.mocap_pos.at[self.mocap_id].set(pos),
                        mocap_quat=data.mocap_quat.at[self.mocap_id].set(quat))
    elbow = jnp.asarray([masking.elbow_guess(jnp.array([-0.16, 0.0, 0.52]), jnp.array([0, -1.0, 0]),
                                             i) for i in range(2)])
    data = self._place_forearms(data, pos, quat, elbow)
    data = mjx.forward(model, data)
    return EnvState(data=data, fields=fields, light=light, toy=toy, bowl=bowl,
                    task=bowl_task.BowlTaskState.initial(), t=jnp.zeros((), jnp.int32),
                    blowup=jnp.zeros((), bool), ctrl=ctrl)

  def step(self, state: EnvState, action) -> EnvState:
    ctrl = jnp.clip(self.action_to_ctrl(action["finger"]), self.ctrl_lo, self.ctrl_hi)
    d = state.data
    quat = action["quat"] / jnp.linalg.norm(action["quat"], axis=-1, keepdims=True)
    d = d.replace(ctrl=ctrl, mocap_pos=d.mocap_pos.at[self.mocap_id].set(action["pos"]),
                  mocap_quat=d.mocap_quat.at[self.mocap_id].set(quat))
    d = self._place_forearms(d, action["pos"], quat, action["elbow"])
    return self._physics(state, d).replace(ctrl=ctrl)

  def _place_forearms(self, d, pos, quat, elbow):
    """Forearm mocap poses for hand targets pos (2, 3), quat (2, 4) and elbows (2, 3)."""
    R = geometry.quat_to_mat(quat)  # (2, 3, 3)
    wrist = pos + jnp.einsum("hij,hj->hi", R, self.wrist_off)
    palm = pos + jnp.einsum("hij,hj->hi", R, self.palm_off)
    x = jax.vmap(masking.forearm_direction)(wrist, palm, elbow)
    y = jnp.cross(jnp.array([0.0, 0.0, 1.0]), x)
    y = y / jnp.maximum(jnp.linalg.norm(y, axis=-1, keepdims=True), 1e-6)
    Rf = jnp.stack([x, y, jnp.cross(x, y)], -1)
    return d.replace(mocap_pos=d.mocap_pos.at[self.forearm_mocap].set(wrist),
                     mocap_quat=d.mocap_quat.at[self.forearm_mocap].set(geometry.mat_to_quat(Rf)))

  def observe(self, state: EnvState) -> dict:
    """hand_pos (2, 3), hand_rot (2, 3, 3) pinch frames; landmarks (2, 21, 3) world;
    T_world_wrist (2, 4, 4); finger (2,) pad offsets; toy_pose, bowl_pose (7,)."""
    d = state.data
    T_wrist = jnp.zeros((2, 4, 4)).at[:, 3, 3].set(1.0)
    T_wrist = T_wrist.at[:, :3, :3].set(d.site_xmat[self.wrist_site].reshape(2, 3, 3))
    T_wrist = T_wrist.at[:, :3, 3].set(d.site_xpos[self.wrist_site])
    return dict(hand_pos=d.xpos[self.hand_body], hand_rot=d.xmat[self.hand_body].reshape(2, 3, 3),
                landmarks=d.site_xpos[self.landmark_site], T_world_wrist=T_wrist,
                finger=d.qpos[self.finger_qadr[:, 0]],
                toy_pose=d.qpos[self.toy_qadr:self.toy_qadr + 7],
                bowl_pose=d.qpos[self.bowl_qadr:self.bowl_qadr + 7])


@functools.lru_cache(maxsize=None)
def make(cfg: HumanEnvConfig = HumanEnvConfig()) -> HumanEnv:
  return HumanEnv(cfg)
