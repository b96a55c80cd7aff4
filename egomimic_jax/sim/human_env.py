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

from egomimic_jax.sim import bowl_task, human_hands, human_scene, variants
from egomimic_jax.sim.env import BowlEnv, EnvConfig, EnvState

SIDES = human_hands.SIDES
NUM_LANDMARKS = human_hands.NUM_LANDMARKS


@dataclasses.dataclass(frozen=True)
class HumanEnvConfig(EnvConfig):
  control_hz: float = 120.0
  episode_s: float = 20.0
  # The person's objects sit a little further left than the robot's (the paper sees a left-right
  # shift between the embodiments' hand positions).
  area_y: tuple[float, float] = (-0.40, 0.18)
  max_qvel: float = 400.0


class HumanEnv(human_hands.HumanHands, BowlEnv):
  """Static description of the human's world; methods are pure functions of an EnvState."""

  def __init__(self, cfg: HumanEnvConfig = HumanEnvConfig()):
    self.cfg = cfg
    self.mj_model = human_scene.human_model(0, 0)
    m = self.mj_model
    self.tables = variants.variant_tables(human_scene.human_model)
    self._init_world(m)
    self._index_hands(m)

  def reset(self, rng, hand_pos=None, hand_quat=None) -> EnvState:
    """A new episode; the hands start at `hand_pos` (2, 3) / `hand_quat` (2, 4) (default: rest,
    identity orientation)."""
    ks = jax.random.split(rng, 10)
    fields, light, toy, bowl, qpos = self._reset_scene(ks)
    pos = self.rest_pos if hand_pos is None else jnp.asarray(hand_pos, jnp.float32)
    quat = (jnp.tile(jnp.array([1.0, 0, 0, 0]), (2, 1)) if hand_quat is None
            else jnp.asarray(hand_quat, jnp.float32))
    qpos, ctrl, data = self._place_hands(fields, qpos, pos, quat)
    return EnvState(data=data, fields=fields, light=light, toy=toy, bowl=bowl,
                    task=bowl_task.BowlTaskState.initial(), t=jnp.zeros((), jnp.int32),
                    blowup=jnp.zeros((), bool), ctrl=ctrl)

  def observe(self, state: EnvState) -> dict:
    """hand_pos (2, 3), hand_rot (2, 3, 3) pinch frames; landmarks (2, 21, 3) world;
    T_world_wrist (2, 4, 4); finger (2,) pad offsets; toy_pose, bowl_pose (7,)."""
    d = state.data
    return dict(self.hand_obs(state), toy_pose=d.qpos[self.toy_qadr:self.toy_qadr + 7],
                bowl_pose=d.qpos[self.bowl_qadr:self.bowl_qadr + 7])


@functools.lru_cache(maxsize=None)
def make(cfg: HumanEnvConfig = HumanEnvConfig()) -> HumanEnv:
  return HumanEnv(cfg)
