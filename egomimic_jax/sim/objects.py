"""Task objects built from primitives: plush-like toys and octagonal bowls.

Every toy shares one geom structure (a sphere and a capsule in one free body) and every bowl another
(two bottom plates and eight flared walls), so a single compiled MJX model serves all of them: the
object chosen for an episode is a per-environment override of geom sizes, poses, colors and the
body's inertia (see `variants.py`). A template whose shape needs only one primitive hides the other
inside it, where it can never be touched.

Toy frame: origin at the toy's center, lying on the table with its long axis along x; `rest_z` is the
height of the origin above the table when resting. Bowl frame: origin at the center of the bottom's
underside, z up.
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET


@dataclasses.dataclass(frozen=True)
class Toy:
  name: str
  sphere_r: float
  sphere_pos: tuple[float, float, float]
  capsule_r: float
  capsule_half: float  # half length of the capsule's segment, along x
  capsule_pos: tuple[float, float, float]
  rgba: tuple[float, float, float, float]
  mass: float = 0.04

  @property
  def rest_z(self) -> float:
    """Height of the toy's origin above the table when it rests on its lowest geom."""
    return max(self.sphere_r - self.sphere_pos[2], self.capsule_r - self.capsule_pos[2])

  @property
  def half_extent_x(self) -> float:
    return max(abs(self.sphere_pos[0]) + self.sphere_r,
               abs(self.capsule_pos[0]) + self.capsule_half + self.capsule_r)

  @property
  def grasp_width(self) -> float:
    """Width across the long axis (what the fingers close on), meters."""
    return 2 * max(self.sphere_r, self.capsule_r)


TOYS = (
    Toy("ball", 0.029, (0, 0, 0), 0.010, 0.004, (0, 0, 0), (0.90, 0.25, 0.25, 1)),
    Toy("bear", 0.019, (0.036, 0, 0.001), 0.021, 0.012, (-0.008, 0, 0), (0.60, 0.40, 0.22, 1)),
    Toy("caterpillar", 0.020, (0.038, 0, 0.002), 0.018, 0.024, (-0.006, 0, 0), (0.35, 0.80, 0.30, 1)),
    Toy("duck", 0.026, (-0.006, 0, 0), 0.013, 0.010, (0.024, 0, 0.012), (0.95, 0.85, 0.20, 1)),
    Toy("peanut", 0.023, (-0.018, 0, 0), 0.021, 0.006, (0.018, 0, 0), (0.75, 0.45, 0.85, 1)),
)


@dataclasses.dataclass(frozen=True)
class Bowl:
  name: str
  radius: float  # inradius of the octagonal bottom, meters
  height: float  # wall height along the wall
  rgba: tuple[float, float, float, float]
  flare: float = 0.30  # wall tilt outward, radians
  wall: float = 0.008  # wall thickness
  bottom: float = 0.006  # bottom thickness
  mass: float = 0.12

  @property
  def rim_radius(self) -> float:
    """Radius of the wall's midline at the rim (where the fingers pinch)."""
    return self.radius + self.wall / 2 + self.height * math.sin(self.flare)

  @property
  def rim_z(self) -> float:
    return self.bottom + self.height * math.cos(self.flare)


BOWLS = (
    Bowl("small", 0.060, 0.050, (0.25, 0.45, 0.90, 1)),
    Bowl("medium", 0.072, 0.055, (0.95, 0.55, 0.15, 1)),
    Bowl("wide", 0.085, 0.045, (0.30, 0.75, 0.70, 1)),
)

N_BOWL_WALLS = 8
# Smooth plastic. The table (1.2) and the finger pads (2.0) keep their own, larger coefficients in
# contact with the bowl (MuJoCo uses the larger of the pair), so only the toy slides more easily.
BOWL_FRICTION = "0.5 0.01 0.001"
# Every contact of a bowl scene (robot or human) has sliding friction only. MJX builds the
# constraint rows of each contact dimensionality as their own group of operations: with the toy at
# condim 6 (rolling friction) and the finger pads at 4 (torsional), the resting scene's 69 contacts
# gave 498 rows in three groups, at condim 3 276 rows in one, and the physics runs 1.4x faster
# (CPU, docs/PERFORMANCE.md). The Laundry and Groceries scenes keep the pads at condim 4: pinching
# a bag's handle needs torsional friction.
BOWL_SCENE_CONDIM = 3
# Damping of the toy's free joint (N m s/rad on its rotation): for the 0.04 kg, 29 mm toy rolling
# at 0.3 m/s it resists about as the rolling friction it replaces did (0.003 against 0.004 N m) and
# stops it within about 4 cm; 0.001 would hold it in a tipped bowl. On the translation (N s/m) it
# is negligible: 1e-4 N at 0.3 m/s against 0.24 N of sliding friction.
TOY_ROLL_DAMPING = 3e-4
# The collision broad phase of a bowl scene keeps the 4 nearest candidate pairs of each collision
# function (the rig's default is 6; planes are never culled). In demonstrator episodes with 6 kept
# (bench/contact_pairs.py) the teleoperator never touched more than 4 pairs of one function at
# once, the person 5 or 6 pad-wall pairs in 7 of 57,600 steps; 3 would cut rim grasps. 55 contacts
# instead of 69, 1.23x the physics on the CPU, the demonstrators' points unchanged
# (docs/PERFORMANCE.md).
BOWL_SCENE_MAX_GEOM_PAIRS = 4
# Of those 55 contacts (all condim 3: one group), the solver gets the 24 deepest. In demonstrator
# episodes (bench/contact_pairs.py, 16 each, every control step) at most 22 (teleoperator) and 23
# (person) touched at once. Every contact row costs the solver: 24 kept run 1.56x the physics of
# all 55 on the CPU (28 kept: 1.35x). Where more would touch, the shallowest wait a substep
# (the deepest are always kept), so a cap that binds costs a little penetration, not a contact
# lost for good (docs/PERFORMANCE.md).
BOWL_SCENE_MAX_CONTACT_POINTS = 24


def _fmt(v) -> str:
  return " ".join(f"{x:.6g}" for x in v)


def _quat_mul(a, b):
  w1, x1, y1, z1 = a
  w2, x2, y2, z2 = b
  return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
          w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)


def toy_element(toy: Toy, pos=(1.0, 0.0, 0.1)) -> ET.Element:
  body = ET.Element("body", name="toy", pos=_fmt(pos))
  # A plush toy stops within a few cm instead of rolling off the table like a rigid ball (which
  # would end the episode's scoring after the first pour). Damping on the free joint does that
  # (TOY_ROLL_DAMPING) instead of rolling friction, so the toy's contacts stay at condim 3 like
  # every other contact of a bowl scene (BOWL_SCENE_CONDIM).
  ET.SubElement(body, "joint", name="toy", type="free", damping=f"{TOY_ROLL_DAMPING:.6g}")
  # Sliding friction 0.6, like fabric on plastic: MuJoCo takes the larger of two geoms'
  # coefficients, so this (with the bowl's 0.5) lowers only toy-on-bowl friction, and a toy in a
  # tipped bowl slides out; against the table (1.2) and the finger pads (2.0) nothing changes.
  common = dict(contype="2", conaffinity="29", condim=str(BOWL_SCENE_CONDIM), friction="0.6",
                rgba=_fmt(toy.rgba), group="0")
  ET.SubElement(body, "geom", name="toy_sphere", type="sphere", size=_fmt([toy.sphere_r]),
                pos=_fmt(toy.sphere_pos), mass=f"{toy.mass * 0.6:.6g}", **common)
  ET.SubElement(body, "geom", name="toy_capsule", type="capsule",
                size=_fmt([toy.capsule_r, toy.capsule_half]), pos=_fmt(toy.capsule_pos),
                quat="0.707107 0 0.707107 0", mass=f"{toy.mass * 0.4:.6g}", **common)
  return body


def bowl_element(bowl: Bowl, pos=(1.0, 0.5, 0.0)) -> ET.Element:
  body = ET.Element("body", name="bowl", pos=_fmt(pos))
  ET.SubElement(body, "freejoint", name="bowl")
  rgba = _fmt(bowl.rgba)
  n = N_BOWL_WALLS
  m_bottom = bowl.mass * 0.3 / 2
  m_wall = bowl.mass * 0.7 / n
  # Two squares turned by 45 degrees, inscribed in the octagon: small gaps at the walls' feet are
  # narrower than any toy, and two boxes keep the bowl's contacts with the table few.
  half_b = (bowl.radius + bowl.wall) / math.cos(math.pi / n) / math.sqrt(2)
  for k, yaw in enumerate((0.0, math.pi / 4)):
    ET.SubElement(body, "geom", name=f"bowl_bottom{k}", type="box",
                  size=_fmt([half_b, half_b, bowl.bottom / 2]),
                  pos=_fmt([0, 0, bowl.bottom / 2]), euler=_fmt([0, 0, yaw]), contype="4",
                  conaffinity="3", condim="3", friction=BOWL_FRICTION, mass=f"{m_bottom:.6g}",
                  rgba=rgba)
  r_mid = bowl.radius + bowl.wall / 2 + 0.5 * bowl.height * math.sin(bowl.flare)
  z_mid = bowl.bottom + 0.5 * bowl.height * math.cos(bowl.flare)
  # Wide enough at the rim to close the octagon where the flare has widened it.
  half_w = (bowl.radius + bowl.wall + bowl.height * math.sin(bowl.flare)) * math.tan(math.pi / n)
  for k in range(n):
    phi = 2 * math.pi * k / n
    q_yaw = (math.cos(phi / 2), 0.0, 0.0, math.sin(phi / 2))
    q_tilt = (math.cos(bowl.flare / 2), 0.0, math.sin(bowl.flare / 2), 0.0)  # top leans outward
    q = _quat_mul(q_yaw, q_tilt)
    ET.SubElement(body, "geom", name=f"bowl_wall{k}", type="box",
                  size=_fmt([bowl.wall / 2, half_w, bowl.height / 2]),
                  pos=_fmt([r_mid * math.cos(phi), r_mid * math.sin(phi), z_mid]), quat=_fmt(q),
                  contype="8", conaffinity="18", condim="3", friction=BOWL_FRICTION,
                  mass=f"{m_wall:.6g}", rgba=rgba)
  return body
