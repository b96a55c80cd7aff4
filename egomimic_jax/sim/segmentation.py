"""Semantic classes of the scene's geoms, shared by rendering masks and evaluation.

A renderer's per-pixel geom ids (-1 = nothing) map to classes with `classes[seg]` after
`class_table`, which appends the background entry.
"""

from __future__ import annotations

import mujoco
import numpy as np

NONE, TABLE, ARM, GRIPPER, TOY, BOWL, OTHER = range(7)
CLASS_NAMES = ("none", "table", "arm", "gripper", "toy", "bowl", "other")
# Bodies of one arm (after the arm's prefix) that make up the gripper: housing and both pads.
GRIPPER_BODIES = ("gripper_link", "left_finger_link", "right_finger_link")
ARM_PREFIXES = ("left/", "right/")


def geom_classes(mj_model: mujoco.MjModel) -> np.ndarray:
  """(G,) int class of every geom: TABLE, ARM, GRIPPER, TOY, BOWL or OTHER (decor)."""
  out = np.full(mj_model.ngeom, OTHER, np.int32)
  for g in range(mj_model.ngeom):
    body = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_BODY, mj_model.geom_bodyid[g]) or ""
    name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
    if name == "table" or (mj_model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE and body == "world"):
      out[g] = TABLE
    elif body.startswith(ARM_PREFIXES):
      out[g] = GRIPPER if body.split("/", 1)[1] in GRIPPER_BODIES else ARM
    elif body == "toy":
      out[g] = TOY
    elif body == "bowl":
      out[g] = BOWL
  return out


def class_table(mj_model: mujoco.MjModel) -> np.ndarray:
  """(G + 1,) classes with NONE last, so that `table[seg]` maps seg = -1 to NONE."""
  return np.concatenate([geom_classes(mj_model), [NONE]]).astype(np.int32)


def iou(pred_cls: np.ndarray, ref_cls: np.ndarray, cls: int) -> float:
  """Intersection over union of one class between two (H, W) class images (nan if both lack it)."""
  a, b = pred_cls == cls, ref_cls == cls
  union = np.sum(a | b)
  return float(np.sum(a & b) / union) if union else float("nan")
