"""The laundry task's t-shirt as an articulated garment: rigid thin panels joined by hinges.

Why not cloth: MJX's JAX implementation has no flex (deformable) bodies, and a mass-spring cloth of
hundreds of bodies would cost more than the rest of the scene. Folding a t-shirt the way the paper's
task does it (right sleeve over the body, left sleeve over the body, then the body in half) needs
only a few fold lines, so the shirt is built from the pieces between those lines:

  top       the upper body half (collar side), root body with a free joint
  sleeve_r  hinged to the top along the right side seam (fold line 1)
  sleeve_l  hinged to the top along the left side seam (fold line 2)
  bottom_r  the lower body half's right side, hinged to the top along the waist (fold line 3)
  bottom_l  the lower body half's left side, same hinge line

Each panel is a 4 mm box of a few grams. The lower half is two panels side by side: a real shirt
lifted at one hem corner folds only that side, so the final fold needs both hands (both arms).

Hinges: a weak spring toward flat (fabric's bending stiffness) and damping (the fabric's internal
friction, which stops a dropped flap from flapping). The spring is weaker than the weight of any
flap at either rest state, so a flap lying flat stays flat and a flap folded over stays folded, the
two stable states of real fabric. Hinge axes run along the panels' top surface, so a flap turned
by pi lies one thickness above the panel it is folded onto.

Grasping: a parallel gripper cannot pinch a 4 mm panel lying on a table, but it can pinch a hem.
Each flap carries a knob (a 7 mm sphere: the rolled cuff of a sleeve, the hem at a bottom corner)
on its free edge. Fingers touch only the knobs, through explicit contact pairs of dimension 3
(no torsional friction): a knob pinched between two pads turns freely about the line through the
two contacts, like fabric bending at the pinch. Closing the fingers along the fold line therefore
lets the gripper carry the knob along the fold's arc with a constant orientation while the flap
turns under it; with torsional friction the pinch would hold the flap's angle rigidly and the
hinge would fight the wrist. Panels touch only the table (no self-collision: the hinge limits and
the knobs resting on the table keep folded flaps on top; nothing else needs layers), which keeps
MJX's contact set small.

Shirt frame: origin on the table at the middle of the waist fold line, x toward the collar, y to
the shirt's left (the robot's left at yaw 0: the collar points away from the robot), z up.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

from egomimic_jax.sim import scene

PANELS = ("top", "sleeve_r", "sleeve_l", "bottom_r", "bottom_l")
FLAPS = PANELS[1:]  # the hinged panels, in hinge order
KNOBS = ("cuff_r", "cuff_l", "hem_r", "hem_l")  # one per flap, same order as FLAPS

# Collision bits (rig.xml: 1 table, 2 toy, 4 bowl bottom, 8 bowl wall, 16 finger). Panels reuse the
# bowl-bottom bit, which the table collides with and the fingers do not; knobs get their own bit,
# touched by the table only, and meet the fingers through explicit pairs.
PANEL_CONTYPE, KNOB_CONTYPE = 4, 32


@dataclasses.dataclass(frozen=True)
class Shirt:
  """Dimensions in meters (a child-size shirt: the rig's arms reach about 0.55 m from a shoulder)."""
  width: float = 0.22  # body, across (y)
  top_len: float = 0.12  # upper body half, waist to collar (x)
  bottom_len: float = 0.12  # lower body half, hem to waist (x)
  sleeve_len: float = 0.08  # sleeve, side seam to cuff (y)
  sleeve_width: float = 0.09  # sleeve along the side seam (x), ends at the shoulder line
  half_thick: float = 0.002
  knob_r: float = 0.007
  hem_inset: float = 0.025  # hem knobs this far in from the body's sides (y)
  mass_top: float = 0.020
  mass_bottom: float = 0.010  # each lower panel
  mass_sleeve: float = 0.006
  mass_knob: float = 0.001
  stiffness: float = 2e-4  # N m / rad toward flat
  damping: float = 1e-3  # N m s / rad
  armature: float = 2e-5  # kg m^2, keeps the light flaps' hinges well conditioned
  friction: float = 0.8  # cotton on the table

  @property
  def fold_y(self) -> float:
    """|y| of the sleeve fold lines (the side seams)."""
    return self.width / 2

  def knob_pos(self) -> dict:
    """Knob centers in the shirt frame, lying flat: name -> (x, y, z)."""
    r = self.knob_r
    xs = self.top_len - self.sleeve_width / 2
    ys = self.width / 2 + self.sleeve_len + 0.5 * r
    xh = -self.bottom_len - 0.5 * r
    yh = self.width / 2 - self.hem_inset
    return {"cuff_r": (xs, -ys, r), "cuff_l": (xs, ys, r), "hem_r": (xh, -yh, r), "hem_l": (xh, yh, r)}

  def hinge(self, flap: str) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(point on the axis, axis) of a flap's hinge in the shirt frame; turning by +pi folds it."""
    z = 2 * self.half_thick
    return {"sleeve_r": ((0.0, -self.fold_y, z), (-1.0, 0.0, 0.0)),
            "sleeve_l": ((0.0, self.fold_y, z), (1.0, 0.0, 0.0)),
            "bottom_r": ((0.0, 0.0, z), (0.0, 1.0, 0.0)),
            "bottom_l": ((0.0, 0.0, z), (0.0, 1.0, 0.0))}[flap]

  def panel_box(self, panel: str) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(center, half sizes) of a panel's box in the shirt frame, lying flat."""
    h, w = self.half_thick, self.width
    return {
        "top": ((self.top_len / 2, 0.0, h), (self.top_len / 2, w / 2, h)),
        "sleeve_r": ((self.top_len - self.sleeve_width / 2, -(w + self.sleeve_len) / 2, h),
                     (self.sleeve_width / 2, self.sleeve_len / 2, h)),
        "sleeve_l": ((self.top_len - self.sleeve_width / 2, (w + self.sleeve_len) / 2, h),
                     (self.sleeve_width / 2, self.sleeve_len / 2, h)),
        "bottom_r": ((-self.bottom_len / 2, -w / 4, h), (self.bottom_len / 2, w / 4, h)),
        "bottom_l": ((-self.bottom_len / 2, w / 4, h), (self.bottom_len / 2, w / 4, h)),
    }[panel]

  @property
  def extent(self) -> tuple[tuple[float, float], tuple[float, float]]:
    """((x_min, x_max), (y_min, y_max)) of the flat shirt in its frame, knobs included."""
    k = self.knob_pos()
    return ((k["hem_r"][0] - self.knob_r, self.top_len),
            (k["cuff_r"][1] - self.knob_r, k["cuff_l"][1] + self.knob_r))


SHIRT = Shirt()


def _fmt(v) -> str:
  return " ".join(f"{x:.6g}" for x in v)


def shirt_element(shirt: Shirt = SHIRT, pos=(0.35, 0.0, 0.0)) -> ET.Element:
  """The shirt's body tree (root `shirt_top` with a free joint named `shirt`), lying flat."""
  geom_common = dict(contype=str(PANEL_CONTYPE), conaffinity="0", condim="3",
                     friction=f"{shirt.friction:g} 0.005 0.0001", rgba="0.2 0.4 0.8 1")
  root = ET.Element("body", name="shirt_top", pos=_fmt(pos))
  ET.SubElement(root, "freejoint", name="shirt")
  c, s = shirt.panel_box("top")
  ET.SubElement(root, "geom", name="top", type="box", pos=_fmt(c), size=_fmt(s),
                mass=f"{shirt.mass_top:g}", **geom_common)
  knobs = shirt.knob_pos()
  for flap, knob in zip(FLAPS, KNOBS):
    anchor, axis = shirt.hinge(flap)
    # The flap's body frame sits on its hinge line, so its geoms are offset from the anchor.
    body = ET.SubElement(root, "body", name=f"shirt_{flap}", pos=_fmt(anchor))
    ET.SubElement(body, "joint", name=f"shirt_{flap}", type="hinge", axis=_fmt(axis),
                  range="-0.3 3.2", stiffness=f"{shirt.stiffness:g}", springref="0",
                  damping=f"{shirt.damping:g}", armature=f"{shirt.armature:g}")
    c, s = shirt.panel_box(flap)
    rel = lambda p: [p[i] - anchor[i] for i in range(3)]
    mass = shirt.mass_sleeve if flap.startswith("sleeve") else shirt.mass_bottom
    ET.SubElement(body, "geom", name=flap, type="box", pos=_fmt(rel(c)), size=_fmt(s),
                  mass=f"{mass:g}", **geom_common)
    ET.SubElement(body, "geom", name=knob, type="sphere", pos=_fmt(rel(knobs[knob])),
                  size=_fmt([shirt.knob_r]), mass=f"{shirt.mass_knob:g}", rgba="0.2 0.4 0.8 1",
                  contype=str(KNOB_CONTYPE), conaffinity="1", condim="3",
                  friction=f"{shirt.friction:g} 0.005 0.0001")
  return root


ROBOT_PADS = tuple(f"{arm}/{pad}" for arm in scene.ARMS for pad in ("left_pad", "right_pad"))


def contact_pairs(pads=ROBOT_PADS) -> ET.Element:
  """Explicit pad-knob pairs for the finger pad geoms `pads` (the robot's, or the human hands'):
  condim 3 (no torsional or rolling friction, see the module's docstring), the finger pads'
  sliding friction, and the rig's contact stiffness. (A pair does not inherit the geoms'
  solref/solimp; MuJoCo's pair defaults are soft enough that the fingers' 18 N squeeze a few-gram
  knob flat: soft contacts scale with the effective mass.)"""
  contact = ET.Element("contact")
  for pad in pads:
    for knob in KNOBS:
      ET.SubElement(contact, "pair", geom1=pad, geom2=knob, condim="3",
                    friction="2 2 0.005 0.0001 0.0001", solref="0.008 1",
                    solimp="0.95 0.99 0.001")
  return contact


def laundry_xml(shirt: Shirt = SHIRT) -> str:
  """The rig with both arms and the shirt, as an MJCF string."""
  root = ET.fromstring(scene.rig_xml([shirt_element(shirt)]))
  root.append(contact_pairs())
  return ET.tostring(root, encoding="unicode")
