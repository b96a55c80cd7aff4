"""The person's two hands in a task world: what every human scene (sim/human_scene.py) adds to the
robot's world of the same task.

`HumanHands` is mixed into a task world (a BowlEnv subclass: the bowl, Laundry, Groceries) in
front of it, and replaces what the robot's arms did there:
  - the action is a dict (human_env.py's module docstring): pinch-point and orientation targets of
    both hands' mocap bodies, pad offsets, elbow guesses; `step` sets them and runs the world's
    physics, blow-up guard and task update (BowlEnv._physics);
  - `_reset_arms` (which the robot worlds' `reset` calls after placing their objects) puts the
    hands at rest instead of the arms at home;
  - `hand_obs` reads the hands' poses, MPS landmark sites and wrist frames.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from egomimic_jax import geometry
from egomimic_jax.data import masking
from egomimic_jax.sim import human_scene, variants

SIDES = human_scene.SIDES
NUM_LANDMARKS = 21
# Where the head is at reset (the expert's nominal eye, looking ahead), for the first elbow guess.
_EYE0, _VIEW0 = (-0.16, 0.0, 0.52), (0.0, -1.0, 0.0)


class HumanHands:
  """Hand indices and the hand-side halves of reset, step and observe (module docstring)."""

  def _index_hands(self, m: mujoco.MjModel) -> None:
    """Indices of both hands, their pads, landmark sites and forearms in the scene `m`."""
    if abs(self.substeps * m.opt.timestep * self.cfg.control_hz - 1) > 1e-6:
      raise ValueError(f"control_hz {self.cfg.control_hz} is not a whole number of "
                       f"{m.opt.timestep} s physics steps")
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
    hand_bodies = set(_hand_bodies(m))
    self.hand_geoms = np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] in hand_bodies])
    side_of = lambda g: SIDES.index(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY,
                                                      _root(m, m.geom_bodyid[g])).split("/")[0])
    self.hand_geom_side = np.array([side_of(g) for g in self.hand_geoms])
    self.rest_pos = jnp.asarray([human_scene.REST_POS[s] for s in SIDES], jnp.float32)
    self.rest_quat = jnp.tile(geometry.mat_to_quat(jnp.asarray(human_scene.rest_rot(),
                                                               jnp.float32)), (2, 1))

  @staticmethod
  def action_to_ctrl(finger):
    """(..., 2) pad offsets -> (..., 4) controls: left index, left thumb, right index, right
    thumb."""
    return jnp.repeat(finger, 2, axis=-1)

  # ---- reset -----------------------------------------------------------------------------------
  def _place_hands(self, fields, qpos, pos, quat):
    """The hands at pinch points pos (2, 3), orientations quat (2, 4), pads open, in a scene whose
    objects are placed in qpos (nq,). -> (qpos, ctrl (4,), mjx.Data after forward)."""
    for i in range(2):
      qpos = qpos.at[self.hand_qadr[i]:self.hand_qadr[i] + 7].set(jnp.r_[pos[i], quat[i]])
    finger = jnp.full((2,), human_scene.FINGER_OPEN, jnp.float32)
    qpos = qpos.at[self.finger_qadr.ravel()].set(jnp.repeat(finger, 2))
    model = variants.apply(self.model, fields)
    ctrl = self.action_to_ctrl(finger)
    data = mjx.make_data(model)
    data = data.replace(qpos=qpos, ctrl=ctrl, mocap_pos=data.mocap_pos.at[self.mocap_id].set(pos),
                        mocap_quat=data.mocap_quat.at[self.mocap_id].set(quat))
    elbow = jnp.asarray([masking.elbow_guess(jnp.array(_EYE0), jnp.array(_VIEW0), i)
                         for i in range(2)])
    data = self._place_forearms(data, pos, quat, elbow)
    return qpos, ctrl, mjx.forward(model, data)

  def _reset_arms(self, k_mount, k_home, fields, qpos, body_pos=None):
    """What the robot worlds' reset does with the arms, done with the hands: both at rest
    (human_scene.REST_POS, rest_rot). Same signature and returns as BowlEnv._reset_arms; the keys
    are unused (a person has no mount to perturb). The renderer reads geom_size from the fields,
    so it is added where the task world does not vary it."""
    del k_mount, k_home
    fields = dict(fields)
    fields["body_pos"] = (jnp.asarray(self.mj_model.body_pos, jnp.float32) if body_pos is None
                          else body_pos)
    fields.setdefault("geom_size", jnp.asarray(self.mj_model.geom_size, jnp.float32))
    qpos, ctrl, data = self._place_hands(fields, qpos, self.rest_pos, self.rest_quat)
    return fields, qpos, ctrl, data

  # ---- step ------------------------------------------------------------------------------------
  def step(self, state, action):
    """One 120 Hz control step of the action dict (human_env.py's module docstring)."""
    d = self.controlled(state, action)
    return self._physics(state, d).replace(ctrl=d.ctrl)

  def controlled(self, state, action):
    """state.data with the finger controls, hand and forearm mocap poses of the action dict set:
    what `step` hands to the physics substeps."""
    ctrl = jnp.clip(self.action_to_ctrl(action["finger"]), self.ctrl_lo, self.ctrl_hi)
    d = state.data
    quat = action["quat"] / jnp.linalg.norm(action["quat"], axis=-1, keepdims=True)
    d = d.replace(ctrl=ctrl, mocap_pos=d.mocap_pos.at[self.mocap_id].set(action["pos"]),
                  mocap_quat=d.mocap_quat.at[self.mocap_id].set(quat))
    return self._place_forearms(d, action["pos"], quat, action["elbow"])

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

  # ---- observations ----------------------------------------------------------------------------
  def hand_obs(self, state) -> dict:
    """hand_pos (2, 3), hand_rot (2, 3, 3) pinch frames; landmarks (2, 21, 3) world;
    T_world_wrist (2, 4, 4); finger (2,) pad offsets (m)."""
    d = state.data
    T_wrist = jnp.zeros((2, 4, 4)).at[:, 3, 3].set(1.0)
    T_wrist = T_wrist.at[:, :3, :3].set(d.site_xmat[self.wrist_site].reshape(2, 3, 3))
    T_wrist = T_wrist.at[:, :3, 3].set(d.site_xpos[self.wrist_site])
    return dict(hand_pos=d.xpos[self.hand_body], hand_rot=d.xmat[self.hand_body].reshape(2, 3, 3),
                landmarks=d.site_xpos[self.landmark_site], T_world_wrist=T_wrist,
                finger=d.qpos[self.finger_qadr[:, 0]])


def _root(m, b):
  while m.body_parentid[b] != 0:
    b = m.body_parentid[b]
  return b


def _hand_bodies(m):
  names = {f"{s}/{b}" for s in SIDES for b in ("hand", "forearm")}
  return [b for b in range(m.nbody)
          if mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, _root(m, b)) in names]
