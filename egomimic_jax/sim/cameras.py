"""The rig's cameras rendered from an environment state, inside jit (see `render.py`).

The head camera (`cam_high`, the Aria-like camera) and the two wrist cameras may have different
resolutions; each gets its own static `RenderModel`. Intrinsics follow from MuJoCo's vertical field
of view: f = (H / 2) / tan(fovy / 2) pixels, principal point at the image center, no distortion.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from egomimic_jax import geometry
from egomimic_jax.robots import viperx
from egomimic_jax.sim import render, scene

HEAD = "cam_high"
WRISTS = ("left/wrist_cam", "right/wrist_cam")


class Pose(NamedTuple):
  """What the cameras read of a state's mjx.Data: geom_xpos (G, 3), geom_xmat (G, 3, 3), cam_xpos
  (C, 3), cam_xmat (C, 3, 3) (leading batch axes allowed)."""
  geom_xpos: jax.Array
  geom_xmat: jax.Array
  cam_xpos: jax.Array
  cam_xmat: jax.Array


def pose_of(data) -> Pose:
  """The cameras' part of mjx.Data (or MjData)."""
  return Pose(data.geom_xpos, data.geom_xmat, data.cam_xpos, data.cam_xmat)


class Snapshot(NamedTuple):
  """An environment as CameraRig renders it, without the rest of its state: data (Pose), fields
  {"geom_size" (G, 3), "geom_rgba" (G, 4)} and light (the state's renderer lighting dict). Lets
  a program record poses cheaply and another render them later."""
  data: Pose
  fields: dict
  light: dict


def map_frames(fn, frames, episodes, chunk: int):
  """fn(frame, episode) of every (episode, frame) item, `chunk` items at a time (lax.map): frames'
  leaves (B, n, ...), episodes' leaves (B, ...) (what stays fixed in an episode: geom fields,
  light), each item gathering its own episode's by index -> fn's outputs with leading axes (B, n).
  A collection renders its frames so, in a program apart from its physics."""
  B, n = jax.tree.leaves(frames)[0].shape[:2]
  items = (jax.tree.map(lambda v: v.reshape((B * n,) + v.shape[2:]), frames),
           jnp.repeat(jnp.arange(B), n))

  def one(item):
    f, b = item
    return fn(f, jax.tree.map(lambda v: v[b], episodes))

  out = jax.lax.map(one, items, batch_size=chunk)
  return jax.tree.map(lambda v: v.reshape((B, n) + v.shape[1:]), out)


def snapshot(state) -> Snapshot:
  """The Snapshot of an env state (any task world's)."""
  return Snapshot(pose_of(state.data),
                  {k: state.fields[k] for k in ("geom_size", "geom_rgba")}, state.light)


@dataclasses.dataclass(frozen=True)
class CameraRig:
  head: render.RenderModel
  wrist: render.RenderModel
  head_id: int
  wrist_ids: tuple[int, int]

  @classmethod
  def build(cls, mj_model: mujoco.MjModel, head_hw=(240, 320), wrist_hw=(120, 160)):
    cid = lambda n: mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_CAMERA, n)
    return cls(head=render.build(mj_model, *head_hw), wrist=render.build(mj_model, *wrist_hw),
               head_id=cid(HEAD), wrist_ids=tuple(cid(n) for n in WRISTS))

  def _geoms(self, state):
    return render.geoms_from_data(state.data, state.fields["geom_size"], state.fields["geom_rgba"])

  def render_head(self, state):
    """One environment's head camera (state: an env state or a Snapshot): rgb (H, W, 3) uint8,
    depth (H, W), seg (H, W) geom ids."""
    cam = render.cameras_from_data(self.head, state.data, [self.head_id])
    cam = jax_tree_index(cam, 0)
    return render.render(self.head, self._geoms(state), cam, state.light)

  def render_wrists(self, state):
    """Both wrist cameras (state: an env state or a Snapshot): (2, h, w, 3), (2, h, w),
    (2, h, w)."""
    cams = render.cameras_from_data(self.wrist, state.data, list(self.wrist_ids))
    return render.render_cameras(self.wrist, self._geoms(state), cams, state.light)


def jax_tree_index(cam: render.Camera, i: int) -> render.Camera:
  return render.Camera(*(x[i] for x in cam))


def intrinsics(fovy_deg: float, height: int, width: int) -> np.ndarray:
  """(3, 3) OpenCV intrinsics of a MuJoCo camera rendered at height x width."""
  f = float(geometry.fovy_to_focal(fovy_deg, height))
  return np.array([[f, 0, width / 2 - 0.5], [0, f, height / 2 - 0.5], [0, 0, 1.0]])


def T_world_camera_cv(cam_xpos, cam_xmat) -> np.ndarray:
  """(4, 4) pose of a MuJoCo camera in the world, in OpenCV axes (x right, y down, z forward)."""
  T = np.eye(4)
  T[:3, :3] = np.asarray(cam_xmat).reshape(3, 3)
  T[:3, 3] = cam_xpos
  return T @ np.asarray(geometry.T_MJCAM_CV)


def rig_calibration(mj_model: mujoco.MjModel, head_hw) -> dict:
  """The rig's nominal calibration (what collections write as calibration.json): head-camera
  pinhole at head_hw (H, W) and T_camera_base_<arm> (4, 4) per arm, OpenCV camera axes. The
  per-episode mount perturbation is, as in a lab, not in it."""
  m = mj_model
  d = mujoco.MjData(m)
  mujoco.mj_forward(m, d)  # cameras are placed by mj_camlight, which mj_kinematics skips
  cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, HEAD)
  T_world_cam = T_world_camera_cv(d.cam_xpos[cid], d.cam_xmat[cid])
  out = dict(head_camera=dict(
      name=HEAD, model="pinhole", height=head_hw[0], width=head_hw[1],
      K=intrinsics(m.cam_fovy[cid], *head_hw).tolist(), distortion=[0.0] * 5,
      frame="OpenCV (x right, y down, z forward)"))
  for arm in scene.ARMS:
    T_world_base = viperx.T_world_base_from_model(m, arm)
    out[f"T_camera_base_{arm}"] = (np.linalg.inv(T_world_cam) @ T_world_base).tolist()
  return out
