"""Scene assembly: the rig (assets/rig.xml), two ViperX 300 S arms (assets/viperx300s.xml) and a
task's objects, composed into one MJCF string and compiled by MuJoCo.

Names: every arm element is prefixed with its arm ("left/waist", "right/tcp"). Actuator order is
left arm (6 joints, left finger, right finger), then the right arm: `ctrl` has 16 entries while an
action has 14 (one gripper value per arm drives both fingers, see `env.action_to_ctrl`).
"""

from __future__ import annotations

import copy
import functools
import pathlib
import xml.etree.ElementTree as ET

import mujoco

from egomimic_jax.sim import objects

ASSETS = pathlib.Path(__file__).resolve().parents[2] / "assets"
ARMS = ("left", "right")
ARM_JOINTS = ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate")
FINGER_JOINTS = ("left_finger", "right_finger")


def _prefix_names(elem: ET.Element, prefix: str) -> None:
  for e in elem.iter():
    for key in ("name", "joint", "site", "body", "tendon"):
      if key in e.attrib:
        e.attrib[key] = prefix + e.attrib[key]


def _arm_elements(prefix: str) -> tuple[ET.Element, list[ET.Element]]:
  tree = ET.parse(ASSETS / "viperx300s.xml").getroot()
  base = copy.deepcopy(tree.find("worldbody/body"))
  acts = [copy.deepcopy(a) for a in tree.find("actuator")]
  _prefix_names(base, prefix)
  for a in acts:
    _prefix_names(a, prefix)
  return base, acts


def rig_xml(extra_bodies: list[ET.Element] = ()) -> str:
  """The rig with both arms and `extra_bodies` appended to the worldbody, as an MJCF string."""
  root = ET.parse(ASSETS / "rig.xml").getroot()
  world = root.find("worldbody")
  actuator = ET.SubElement(root, "actuator")
  for arm in ARMS:
    mount = world.find(f"body[@name='{arm}/mount']")
    base, acts = _arm_elements(f"{arm}/")
    mount.append(base)
    actuator.extend(acts)
  for b in extra_bodies:
    world.append(b)
  return ET.tostring(root, encoding="unicode")


def set_contact_limits(root: ET.Element, max_geom_pairs: int | None = None,
                       max_contact_points: int | None = None) -> ET.Element:
  """Sets the rig's MJX contact limits (its custom numerics) in an MJCF tree, in place:
  `max_geom_pairs` candidate pairs of each collision function kept by the broad phase,
  `max_contact_points` deepest contacts of each condim group kept after the narrow phase (-1:
  all). None leaves a limit as it is. Returns `root`."""
  for name, n in (("max_geom_pairs", max_geom_pairs), ("max_contact_points", max_contact_points)):
    if n is not None:
      root.find(f"custom/numeric[@name='{name}']").set("data", str(n))
  return root


def bowl_scene_contacts(root: ET.Element) -> ET.Element:
  """The bowl scenes' contact settings on an MJCF tree (robot or human rig), in place: every
  finger pad (geoms named `*_pad`) at `objects.BOWL_SCENE_CONDIM`, the collision broad phase
  keeping `objects.BOWL_SCENE_MAX_GEOM_PAIRS` pairs per collision function and the solver the
  `objects.BOWL_SCENE_MAX_CONTACT_POINTS` deepest contacts. Returns `root`."""
  for g in root.iter("geom"):
    if g.get("name", "").endswith("_pad"):
      g.set("condim", str(objects.BOWL_SCENE_CONDIM))
  return set_contact_limits(root, objects.BOWL_SCENE_MAX_GEOM_PAIRS,
                            objects.BOWL_SCENE_MAX_CONTACT_POINTS)


def bowl_xml(toy: int = 0, bowl: int = 0) -> str:
  """The Continuous Object-in-Bowl scene with toy template `toy` and bowl template `bowl`, with
  the bowl scenes' contact settings (`bowl_scene_contacts`)."""
  root = ET.fromstring(rig_xml([objects.toy_element(objects.TOYS[toy]),
                                objects.bowl_element(objects.BOWLS[bowl])]))
  return ET.tostring(bowl_scene_contacts(root), encoding="unicode")


@functools.lru_cache(maxsize=None)
def bowl_model(toy: int = 0, bowl: int = 0) -> mujoco.MjModel:
  return mujoco.MjModel.from_xml_string(bowl_xml(toy, bowl))


def arm_joint_names(arm: str) -> list[str]:
  return [f"{arm}/{j}" for j in ARM_JOINTS]


# A rest pose of each arm: TCP about (0.30, +-0.20, 0.12) m, gripper pitched 0.6 rad forward of
# straight down, fingers closing along world y, wrist camera on top of the gripper. Found by least
# squares on MuJoCo's kinematics; the right arm's wrist_rotate then turned by pi (same grasp, the
# camera up instead of down).
HOME_ARM_QPOS = {
    "left": (0.089, 0.152, 1.005, -3.082, 2.129, -0.042),
    "right": (-0.089, 0.152, 1.005, 3.082, 2.129, 0.0426),
}
HOME_FINGER = 0.045
