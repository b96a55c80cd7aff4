"""Groceries with the human demonstrator: the robot's Groceries world (groceries_env.GroceriesEnv:
the bag with its hinged flap and handle, three packs, the points of groceries_task.py) with the
two welded hands of human_scene.py instead of the arms.

Action and rates: the hands' action dict at 120 Hz (human_env.py, human_hands.py). The task's
rest and hold times are the robot's (0.2 s resting inside, 0.1 s holding the handle up), counted
in these control steps. "Handle grasped" is the robot's test with the left hand: its pinch point
within `grasp_dist` of the bar and its pads closed past `grasp_finger` (pads on the 6 mm bar sit
12 mm from the pinch point, open ones 50 mm).

The person's bag positions and packs lie 5 cm further left than the robot's (the left-right shift
between the embodiments' hand positions, as in the bowl human's world).
"""

from __future__ import annotations

import dataclasses
import functools
import xml.etree.ElementTree as ET

import jax.numpy as jnp
import mujoco

from egomimic_jax.sim import groceries_task, human_hands, human_scene
from egomimic_jax.sim.groceries_env import (BAG_POSITIONS, GroceriesConfig, GroceriesEnv,
                                            GroceriesState, grocery_bodies, keep_stacked_contacts)

CONTROL_HZ = 120.0
SHIFT_Y = -0.05  # m, the person's objects against the robot's


@dataclasses.dataclass(frozen=True)
class HumanGroceriesConfig(GroceriesConfig):
  control_hz: float = CONTROL_HZ
  episode_s: float = 10.0
  area_y: tuple[float, float] = (-0.40 + SHIFT_Y, -0.19 + SHIFT_Y)
  max_qvel: float = 400.0
  task: groceries_task.GroceriesTaskConfig = groceries_task.GroceriesTaskConfig(
      rest_steps=round(0.2 * CONTROL_HZ), open_steps=round(0.1 * CONTROL_HZ))


def human_groceries_xml() -> str:
  """The human scene with the bag and the packs (MJCF string)."""
  root = human_scene.human_rig(grocery_bodies())
  keep_stacked_contacts(root)
  return ET.tostring(root, encoding="unicode")


@functools.lru_cache(maxsize=None)
def human_groceries_model() -> mujoco.MjModel:
  return mujoco.MjModel.from_xml_string(human_groceries_xml())


class HumanGroceriesEnv(human_hands.HumanHands, GroceriesEnv):
  """Static description; reset and the bag's and packs' parts are GroceriesEnv's, the hands'
  parts human_hands.HumanHands'."""

  def __init__(self, cfg: HumanGroceriesConfig = HumanGroceriesConfig()):
    self.cfg = cfg
    self.mj_model = human_groceries_model()
    self._init_world(self.mj_model)
    self._index_hands(self.mj_model)
    self.bag_positions = jnp.asarray(BAG_POSITIONS) + jnp.array([0.0, SHIFT_Y])

  def _task_update(self, state, data):
    return groceries_task.update(
        self.cfg.task, state.task, pack_pos=data.xpos[self.pack_body],
        pack_vel=jnp.stack([data.qvel[v:v + 3] for v in self.pack_vadr]),
        bag_pos=data.xpos[self.bag_body], flap_angle=data.qpos[self.flap_qadr],
        handle_pos=data.geom_xpos[self.handle_geom], tcp_pos=data.xpos[self.hand_body[0]],
        finger=data.qpos[self.finger_qadr[0, 0]])

  def observe(self, state: GroceriesState) -> dict:
    """The hands (human_hands.HumanHands.hand_obs) and the objects: pack_pose (N_PACKS, 7),
    bag_pos (3,) world, flap_angle () rad, as GroceriesEnv.observe."""
    d = state.data
    pack_pose = jnp.stack([d.qpos[q:q + 7] for q in self.pack_qadr])
    return dict(self.hand_obs(state), pack_pose=pack_pose,
                bag_pos=d.xpos[self.bag_body], flap_angle=d.qpos[self.flap_qadr])


@functools.lru_cache(maxsize=None)
def make(cfg: HumanGroceriesConfig = HumanGroceriesConfig()) -> HumanGroceriesEnv:
  return HumanGroceriesEnv(cfg)
