"""The human demonstrator's scene: the rig's table and room, the task's objects and two human hands.

No robot and no fixed camera: the person's head (the Aria glasses) is kinematic and rendered from
poses the human expert computes (sim/human_expert.py, sim/aria_camera.py).

The forearms are kinematic (mocap) capsules from each wrist toward a guessed elbow
(data/masking.py `forearm_direction`), the same rule the kinematic hand mask uses.

Each hand is a free body welded to a mocap target (`<side>/hand_target`): the expert moves the
target, the weld pulls the hand through the physics, so the hand pushes and carries the toy and the
bowl only through contact. Thumb and index finger are pads on slide joints (the robot's finger
joint and actuator class: position control, 18 N), closing along the hand's y axis; the other three
fingers, the palm and the forearm are visual-only skin-colored primitives.

Hand frame (origin at the pinch point between thumb and index tips, like the robot's TCP):
  x  the fingers' direction (wrist -> fingertips), y  the closing axis (index on +y, thumb on -y),
  z = x cross y, out of the back of the hand.
Sites `<side>/lm_<i>` are the 21 MPS hand landmarks (data_pipelines/aria/hand_tracking_results.py
LANDMARK_NAMES order) on the bodies that carry them; `<side>/wrist` is the wrist frame MPS reports
(x toward the fingers, z out of the back of the hand).
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from egomimic_jax.sim import objects, scene

SIDES = ("left", "right")
SKIN = (0.87, 0.67, 0.54, 1.0)
SKIN_DARK = (0.80, 0.60, 0.48, 1.0)
SLEEVE = (0.24, 0.30, 0.42, 1.0)
TIMESTEP = 1.0 / 240.0  # 2 physics steps per 120 Hz control step
# Landmark positions in the hand frame (m), MPS order; index/thumb landmarks at their pads are
# offsets from the moving finger bodies (see `_hand_body`).
_PALM_BACK = -0.085  # wrist along x
_PALM_FRONT = -0.03  # knuckles along x
_FINGER_Y = (0.02, 0.0, -0.02)  # middle, ring, pinky seen from the index side... along +y -> -y
FINGER_CLOSED = 0.006  # pad offset from the pinch point when closed on nothing (pads touch), m
FINGER_OPEN = 0.05

WELD_SOLREF = "0.006 1"


def _fmt(v) -> str:
  return " ".join(f"{float(x):.6g}" for x in np.atleast_1d(v))


def _capsule(parent, name, p0, p1, r, rgba, group="1"):
  ET.SubElement(parent, "geom", name=name, type="capsule", fromto=_fmt(np.r_[p0, p1]),
                size=_fmt([r]), rgba=_fmt(rgba), contype="0", conaffinity="0", group=group,
                mass="0")


def _site(parent, name, pos):
  ET.SubElement(parent, "site", name=name, pos=_fmt(pos), size="0.004", group="4")


def landmark_layout(side: str) -> dict[int, tuple[str, np.ndarray]]:
  """MPS landmark index -> (body suffix, position in that body's frame at rest).

  Bodies: "hand" (the palm), "index", "thumb" (the pad bodies, frames parallel to the hand's, origin
  at the pad center). y is mirrored for the left hand so both thumbs point toward the body's middle.
  """
  s = 1.0 if side == "right" else -1.0
  lay = {5: ("hand", [_PALM_BACK, 0.0, 0.015]), 20: ("hand", [-0.055, 0.0, 0.02])}
  # Middle, ring, pinky: proximal at the knuckle, then two curled joints, tip tucked under the palm.
  for (prox, inter, dist, tip), y in zip(((11, 12, 13, 2), (14, 15, 16, 3), (17, 18, 19, 4)),
                                         (0.012, -0.006, -0.022)):
    y = -s * y  # toward the pinky side
    lay[prox] = ("hand", [_PALM_FRONT, y, 0.018])
    lay[inter] = ("hand", [-0.005, y, 0.006])
    lay[dist] = ("hand", [0.002, y, -0.014])
    lay[tip] = ("hand", [-0.012, y, -0.026])
  # Index: proximal at the knuckle (palm), intermediate/distal/tip on the moving pad body.
  lay[8] = ("hand", [_PALM_FRONT, s * 0.03, 0.016])
  lay[9] = ("index", [-0.022, 0.0, 0.012])
  lay[10] = ("index", [-0.008, 0.0, 0.006])
  lay[1] = ("index", [0.008, 0.0, 0.0])
  # Thumb: intermediate near the wrist on the palm's side, distal and tip on the pad body.
  lay[6] = ("hand", [-0.07, -s * 0.035, -0.005])
  lay[7] = ("thumb", [-0.02, 0.0, -0.004])
  lay[0] = ("thumb", [0.008, 0.0, 0.0])
  return {k: (b, np.asarray(p, float)) for k, (b, p) in lay.items()}


FOREARM_SKIN = 0.13  # m of bare forearm from the wrist, then the sleeve
FOREARM_LENGTH = 0.28


def _forearm_body(side: str, pos) -> ET.Element:
  """A kinematic (mocap) forearm along its body's +x from the wrist: visual only. Its pose is set
  every step from the hand's pose and the elbow guess (human_env.HumanEnv.step)."""
  p = f"{side}/"
  body = ET.Element("body", name=p + "forearm", mocap="true", pos=_fmt(pos))
  _capsule(body, p + "forearm_skin", [0.01, 0, 0], [FOREARM_SKIN, 0, 0], 0.027, SKIN)
  _capsule(body, p + "sleeve", [FOREARM_SKIN, 0, 0], [FOREARM_LENGTH, 0, 0], 0.031, SLEEVE)
  return body


def _hand_body(side: str, pos) -> tuple[ET.Element, ET.Element, list[ET.Element]]:
  """(hand body, mocap target body, actuators) of one hand."""
  s = 1.0 if side == "right" else -1.0
  p = f"{side}/"
  target = ET.Element("body", name=p + "hand_target", mocap="true", pos=_fmt(pos))
  hand = ET.Element("body", name=p + "hand", pos=_fmt(pos))
  ET.SubElement(hand, "freejoint", name=p + "hand")
  ET.SubElement(hand, "inertial", pos=_fmt([-0.06, 0, 0.015]), mass="0.45",
                diaginertia="0.0006 0.0009 0.0012")
  lay = landmark_layout(side)
  # Palm: two boxes (the back of the hand and the heel), visual only.
  ET.SubElement(hand, "geom", name=p + "palm", type="box", pos=_fmt([-0.058, 0, 0.016]),
                size="0.03 0.038 0.011", rgba=_fmt(SKIN), contype="0", conaffinity="0",
                group="1", mass="0")
  ET.SubElement(hand, "geom", name=p + "heel", type="ellipsoid", pos=_fmt([-0.082, 0, 0.012]),
                size="0.022 0.034 0.013", rgba=_fmt(SKIN_DARK), contype="0", conaffinity="0",
                group="1", mass="0")
  # Curled middle, ring, pinky fingers.
  for k, (prox, inter, dist, tip) in enumerate(((11, 12, 13, 2), (14, 15, 16, 3), (17, 18, 19, 4))):
    pts = [lay[i][1] for i in (prox, inter, dist, tip)]
    for j in range(3):
      _capsule(hand, f"{p}finger{k}_{j}", pts[j], pts[j + 1], 0.0085 - 0.001 * k, SKIN)
  _capsule(hand, p + "index_base", lay[8][1], lay[8][1] + [0.012, 0, -0.006], 0.009, SKIN)
  _capsule(hand, p + "thumb_base", lay[6][1] + [-0.01, s * 0.01, 0.008], lay[6][1], 0.011, SKIN)
  # Pads on slides: the robot's finger class (joint range, actuator) with skin color.
  pads = []
  for finger, sign in (("index", s), ("thumb", -s)):
    body = ET.SubElement(hand, "body", name=p + finger, pos=_fmt([0, sign * FINGER_OPEN, 0]))
    ET.SubElement(body, "joint", name=p + finger, type="slide", axis=_fmt([0, sign, 0]),
                  range=f"{FINGER_CLOSED} {FINGER_OPEN + 0.01}", armature="0.05", damping="25",
                  ref=f"{FINGER_OPEN}")
    ET.SubElement(body, "geom", name=p + finger + "_pad", type="box", size="0.013 0.006 0.011",
                  rgba=_fmt(SKIN), contype="16", conaffinity="11", condim="4",
                  friction="2.0 0.02 0.002", mass="0.03", group="1")
    if finger == "index":
      _capsule(body, p + "index_link", lay[9][1], lay[1][1], 0.0085, SKIN)
      _capsule(body, p + "index_knuckle", lay[9][1], lay[9][1] + [-0.015, -sign * 0.02, 0.004],
               0.0085, SKIN)
    else:
      _capsule(body, p + "thumb_link", lay[7][1], lay[0][1], 0.0095, SKIN)
      _capsule(body, p + "thumb_root", lay[7][1], lay[7][1] + [-0.03, -sign * 0.018, 0.004],
               0.011, SKIN)
    pads.append(body)
  for i, (b, pos_) in sorted(lay.items()):
    parent = hand if b == "hand" else pads[0 if b == "index" else 1]
    _site(parent, f"{p}lm_{i}", pos_)
  ET.SubElement(hand, "site", name=p + "wrist", pos=_fmt(lay[5][1]), size="0.004", group="4")
  acts = [ET.Element("position", name=p + f, joint=p + f, kp="4000", ctrlrange=f"{FINGER_CLOSED} {FINGER_OPEN + 0.01}",
                     forcerange="-25 25") for f in ("index", "thumb")]
  return hand, target, acts


# Rest positions of the hands' pinch points: in front of the person, above the table edge.
REST_POS = {"left": (0.12, 0.2, 0.12), "right": (0.12, -0.2, 0.12)}


PADS = tuple(f"{s}/{f}_pad" for s in SIDES for f in ("index", "thumb"))


def rest_rot() -> np.ndarray:
  """Hand orientation at rest (3, 3) world: fingers forward and 30 degrees down, closing along
  world y."""
  c, s = np.cos(0.5), np.sin(0.5)
  x = np.array([c, 0.0, -s])
  y = np.array([0.0, 1.0, 0.0])
  return np.stack([x, y, np.cross(x, y)], -1)


def human_rig(extra_bodies=()) -> ET.Element:
  """The rig's table and room with the two hands and `extra_bodies` (a task's objects), as an MJCF
  tree: the robot's arms, mounts, torso and fixed camera are not in it. Task worlds add their own
  parts (contact pairs, size settings) before compiling."""
  root = ET.fromstring(scene.rig_xml([]))
  root.find("option").set("timestep", f"{TIMESTEP:.10g}")
  world = root.find("worldbody")
  # The person replaces the robot: drop the arms, their mounts, the torso and the fixed camera.
  for e in list(world):
    name = e.get("name", "")
    if e.tag in ("body", "camera") and (name.endswith("/mount") or name in ("torso", "cam_high")):
      world.remove(e)
  act = root.find("actuator")
  for a in list(act):
    act.remove(a)
  equality = ET.SubElement(root, "equality")
  for side in SIDES:
    hand, target, acts = _hand_body(side, REST_POS[side])
    world.append(target)
    world.append(hand)
    world.append(_forearm_body(side, REST_POS[side]))
    act.extend(acts)
    ET.SubElement(equality, "weld", name=f"{side}/grip", body1=f"{side}/hand_target",
                  body2=f"{side}/hand", solref=WELD_SOLREF, solimp="0.95 0.99 0.001")
  for b in extra_bodies:
    world.append(b)
  return root


def human_xml(toy: int = 0, bowl: int = 0) -> str:
  """The human bowl-task scene with toy template `toy` and bowl template `bowl` (MJCF string), with
  the bowl scenes' contact settings (`scene.bowl_scene_contacts`), the fingers' too."""
  root = human_rig([objects.toy_element(objects.TOYS[toy]),
                    objects.bowl_element(objects.BOWLS[bowl])])
  return ET.tostring(scene.bowl_scene_contacts(root), encoding="unicode")


@functools.lru_cache(maxsize=None)
def human_model(toy: int = 0, bowl: int = 0) -> mujoco.MjModel:
  return mujoco.MjModel.from_xml_string(human_xml(toy, bowl))
