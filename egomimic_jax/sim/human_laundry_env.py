"""Laundry with the human demonstrator: the robot's shirt world (laundry_env.LaundryEnv: the
articulated shirt, its placement and colors, the task stages of laundry_task.py) with the two
welded hands of human_scene.py instead of the arms.

Action and rates: the hands' action dict at 120 Hz (human_env.py, human_hands.py). The stages'
rest time is the robot's 0.2 s, i.e. 24 of these control steps.

The pads meet the shirt's knobs through explicit contact pairs, as the robot's fingers do
(garment.contact_pairs: no torsional friction, so a pinched knob turns between the pads while its
flap folds). The person's shirt lies 5 cm further left than the robot's (the left-right shift
between the embodiments' hand positions the paper reports, as in the bowl human's world).

`reset(rng, layout=None)`: as LaundryEnv's (layout (3,) shirt x, y, yaw); the hands start at rest.
"""

from __future__ import annotations

import dataclasses
import functools
import xml.etree.ElementTree as ET

import mujoco

from egomimic_jax.sim import garment, human_hands, human_scene, laundry_task
from egomimic_jax.sim.laundry_env import LaundryEnv, LaundryEnvConfig, LaundryState

CONTROL_HZ = 120.0


@dataclasses.dataclass(frozen=True)
class HumanLaundryConfig(LaundryEnvConfig):
  control_hz: float = CONTROL_HZ
  episode_s: float = 7.5
  area_y: tuple[float, float] = (-0.35, 0.25)
  max_qvel: float = 400.0
  task: laundry_task.LaundryTaskConfig = laundry_task.LaundryTaskConfig(
      rest_steps=round(0.2 * CONTROL_HZ))


def human_laundry_xml(shirt: garment.Shirt = garment.SHIRT) -> str:
  """The human scene with the shirt and the pads' knob contacts (MJCF string)."""
  root = human_scene.human_rig([garment.shirt_element(shirt)])
  root.append(garment.contact_pairs(human_scene.PADS))
  return ET.tostring(root, encoding="unicode")


@functools.lru_cache(maxsize=None)
def human_laundry_model(shirt: garment.Shirt = garment.SHIRT) -> mujoco.MjModel:
  return mujoco.MjModel.from_xml_string(human_laundry_xml(shirt))


class HumanLaundryEnv(human_hands.HumanHands, LaundryEnv):
  """Static description; reset, task update and shirt observations are LaundryEnv's, the hands'
  parts human_hands.HumanHands'."""

  def __init__(self, cfg: HumanLaundryConfig = HumanLaundryConfig()):
    self.cfg = cfg
    self.shirt = cfg.task.shirt
    self.mj_model = human_laundry_model(self.shirt)
    self._init_world(self.mj_model)
    self._index_hands(self.mj_model)

  def observe(self, state: LaundryState) -> dict:
    """The hands (human_hands.HumanHands.hand_obs) and the shirt: shirt_pose (7,),
    fold_angles (4,), knob_pos (4, 3) world, as LaundryEnv.observe."""
    d = state.data
    return dict(self.hand_obs(state), shirt_pose=d.qpos[self.shirt_qadr:self.shirt_qadr + 7],
                fold_angles=d.qpos[self.flap_qadr], knob_pos=d.geom_xpos[self.knob_geom])


@functools.lru_cache(maxsize=None)
def make(cfg: HumanLaundryConfig = HumanLaundryConfig()) -> HumanLaundryEnv:
  return HumanLaundryEnv(cfg)
