"""Groceries objects built from primitives: a grocery bag with a lid-like flap and a handle, and
three flat chip packs.

Why the bag is built this way. In the paper the left arm grabs the top of a paper bag's handle and
pulls it up, which opens the bag's mouth; a bag left alone sags shut. A cloth or paper bag is not a
rigid-body object, so the model keeps only what the task depends on: the opening is blocked unless
the handle is held up. The bag is a rigid open box (four walls on the table, the table is its
floor) whose top is covered by a flap hinged along the box's left (+y) top edge. The handle, a
strap loop at the flap's free (right, -y) edge, is what a gripper can pinch. Lifting the handle
swings the flap up about the hinge and clears the opening; released, the flap falls shut under
gravity (its range stops short of upright, so it can never stay open by itself). The flap opens
toward the left arm, which holds it, and leaves the opening's right side free for the right arm.

The bag's walls do not move: the bag is a static body placed per episode (its `body_pos` is a
per-environment model field), so the flap's hinge is the only degree of freedom it adds. MuJoCo
does not collide bodies welded to the same parent, so the closed flap rests on its joint limit
rather than on the walls; packs, fingers and the flap do collide.

Collision bits (rig.xml: 1 table, 2 toy (here: packs), 16 finger): 64 bag walls, 128 flap and
handle. Walls touch packs only; the flap touches packs and fingers; the handle's bar touches fingers;
the handle's posts are visual (the fingers pinch the bar's middle, between the posts).

Bag frame: origin on the table at the center of the bag's footprint, x forward, y left (the
hinge side), z up. Flap frame: origin on the hinge axis, x along the hinge; closed, it equals the
bag frame shifted to the hinge. Pack frame: origin at the pack's center, long axis along x, lying
flat (thin along z).
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET


@dataclasses.dataclass(frozen=True)
class Bag:
  inner_x: float = 0.075  # half inner length along x, m
  inner_y: float = 0.065  # half inner width along y
  height: float = 0.10  # wall height
  wall: float = 0.006  # wall thickness
  flap: float = 0.004  # flap thickness
  handle_r: float = 0.006  # radius of the handle's bar
  handle_half: float = 0.03  # half length of the bar (along x)
  handle_rise: float = 0.04  # bar axis above the flap's top face
  handle_inset: float = 0.012  # bar axis from the flap's free edge, along the flap
  flap_max: float = 1.45  # rad: the hinge's upper limit, short of upright (pi/2)
  wall_mass: float = 0.05
  flap_mass: float = 0.05
  handle_mass: float = 0.01
  rgba: tuple[float, float, float, float] = (0.72, 0.58, 0.40, 1)  # kraft paper
  handle_rgba: tuple[float, float, float, float] = (0.55, 0.42, 0.28, 1)

  @property
  def outer_y(self) -> float:
    return self.inner_y + self.wall

  @property
  def outer_x(self) -> float:
    return self.inner_x + self.wall

  @property
  def flap_width(self) -> float:
    """Hinge to free edge, m (the flap covers the walls' tops)."""
    return 2 * self.outer_y

  @property
  def hinge(self) -> tuple[float, float, float]:
    """Hinge axis point in the bag frame."""
    return (0.0, self.outer_y, self.height)

  @property
  def handle_in_flap(self) -> tuple[float, float, float]:
    """The bar's center in the flap frame (flap closed: add `hinge` for the bag frame)."""
    return (0.0, -self.flap_width + self.handle_inset, self.flap + self.handle_rise)


@dataclasses.dataclass(frozen=True)
class Pack:
  half: tuple[float, float, float] = (0.045, 0.0225, 0.011)  # half extents, m
  mass: float = 0.03

  @property
  def rest_z(self) -> float:
    return self.half[2]


BAG = Bag()
PACK = Pack()
N_PACKS = 3
PACK_RGBA = ((0.95, 0.80, 0.15, 1), (0.85, 0.20, 0.20, 1), (0.20, 0.50, 0.85, 1))
# Plastic film: slides more easily than the toys; table and finger pads keep their larger
# coefficients in contact with it (MuJoCo uses the larger of the pair).
PACK_FRICTION = "0.6 0.01 0.001"
# The Groceries scenes have 122 contact slots after the broad phase: 58 at condim 3 and 64 at
# condim 4 (the finger pads), which MJX's `max_contact_points` caps as two groups, keeping the
# deepest of each. In demonstrator episodes (bench/contact_pairs.py, 10 each, every control step)
# at most 26 and 16 touched at once (teleoperator), 20 and 14 (person). 32 per group run 1.37x
# the physics of all 122 on the CPU (docs/PERFORMANCE.md, "Physics (laundry and groceries ...)").
GROCERIES_MAX_CONTACT_POINTS = 32


def _fmt(v) -> str:
  return " ".join(f"{x:.6g}" for x in v)


def bag_element(bag: Bag = BAG, pos=(0.3, 0.0, 0.0)) -> ET.Element:
  body = ET.Element("body", name="bag", pos=_fmt(pos))
  rgba = _fmt(bag.rgba)
  wall = dict(type="box", contype="64", conaffinity="2", condim="3", rgba=rgba,
              mass=f"{bag.wall_mass:.6g}")
  h2 = bag.height / 2
  for name, x in (("bag_front", -1), ("bag_back", 1)):
    ET.SubElement(body, "geom", name=name, pos=_fmt([x * (bag.inner_x + bag.wall / 2), 0, h2]),
                  size=_fmt([bag.wall / 2, bag.outer_y, h2]), **wall)
  for name, y in (("bag_right", -1), ("bag_left", 1)):
    ET.SubElement(body, "geom", name=name, pos=_fmt([0, y * (bag.inner_y + bag.wall / 2), h2]),
                  size=_fmt([bag.inner_x, bag.wall / 2, h2]), **wall)
  flap = ET.SubElement(body, "body", name="bag_flap", pos=_fmt(bag.hinge))
  # Axis -x: a positive angle lifts the free edge (at -y) up and over toward +y. Damping keeps a
  # released flap from bouncing on its stop; armature keeps the light flap's dof well conditioned.
  ET.SubElement(flap, "joint", name="bag_flap", type="hinge", axis="-1 0 0",
                range=f"0 {bag.flap_max:.6g}", damping="0.002", armature="0.0005",
                solreflimit="0.02 1")
  w = bag.flap_width
  ET.SubElement(flap, "geom", name="bag_flap", type="box", contype="128", conaffinity="18",
                condim="3", size=_fmt([bag.outer_x, w / 2, bag.flap / 2]),
                pos=_fmt([0, -w / 2, bag.flap / 2]), mass=f"{bag.flap_mass:.6g}", rgba=rgba)
  hx, hy, hz = bag.handle_in_flap
  hrgba = _fmt(bag.handle_rgba)
  # condim 3 on the bar: turning inside a pinch costs only sliding friction, so the fingers can
  # hold the bar at a fixed orientation while the flap swings about its hinge.
  ET.SubElement(flap, "geom", name="bag_handle", type="capsule", contype="128",
                conaffinity="16", condim="3", size=_fmt([bag.handle_r, bag.handle_half]),
                pos=_fmt([hx, hy, hz]), quat="0.707107 0 0.707107 0",
                mass=f"{bag.handle_mass:.6g}", rgba=hrgba)
  for k, sx in enumerate((-1, 1)):
    ET.SubElement(flap, "geom", name=f"bag_handle_post{k}", type="box", contype="0",
                  conaffinity="0", size=_fmt([0.003, 0.003, bag.handle_rise / 2]),
                  pos=_fmt([sx * bag.handle_half, hy, bag.flap + bag.handle_rise / 2]),
                  mass="0.001", rgba=hrgba)
  return body


def pack_element(i: int, pack: Pack = PACK, pos=(1.0, 0.0, 0.05)) -> ET.Element:
  body = ET.Element("body", name=f"pack{i}", pos=_fmt(pos))
  ET.SubElement(body, "freejoint", name=f"pack{i}")
  # Packs touch the table (1), each other (2), fingers (16), the bag's walls (64) and the flap (128).
  ET.SubElement(body, "geom", name=f"pack{i}", type="box", size=_fmt(pack.half), contype="2",
                conaffinity="211", condim="3", friction=PACK_FRICTION, mass=f"{pack.mass:.6g}",
                rgba=_fmt(PACK_RGBA[i % len(PACK_RGBA)]))
  return body
