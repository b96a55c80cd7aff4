"""The batch contract between the data pipelines and training.

A batch is a dict of arrays, leading axis B (the data-parallel axis). Robot and hand batches share
keys; the hand batch has no wrist images and no joint actions.

  images/head          (B, H, W, 3) uint8   head camera (cam_high / Aria RGB), undistorted pinhole;
                                            already masked and line-overlaid where the method asks
  images/left_wrist    (B, h, w, 3) uint8   robot only
  images/right_wrist   (B, h, w, 3) uint8   robot only
  proprio              (B, P) float32       normalized; robot P = 14 joints + 6 EEF positions in the
                                            current head-camera frame (ROBOT_PROPRIO), hand P = 6
                                            (both hands' positions in the current camera frame)
  pose_actions         (B, 100, 6) float32  normalized; left xyz, right xyz per step, expressed in the
                                            head-camera frame of the current observation (OpenCV axes)
  pose_mask            (B, 100, 2) bool     step k of arm/hand a is real (not past the episode end,
                                            hand tracked)
  joint_actions        (B, 100, 14) float32 robot only, normalized; per arm 6 joints + gripper
  joint_mask           (B, 100) bool        robot only
  embodiment           (B,) int32           ROBOT or HAND

Chunks are time-major: step k of a robot chunk is 4 s * k / 100 ahead (every 2nd 50 Hz action), of a
hand chunk 1 s * k / 100 ahead (the human is "slowed down" 4x).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

ROBOT, HAND = 0, 1
EMBODIMENT_NAMES = {ROBOT: "robot", HAND: "hand"}  # as normalization statistics name them
CHUNK = 100
POSE_DIM = 6
JOINT_DIM = 14
ROBOT_PROPRIO = JOINT_DIM + POSE_DIM
HAND_PROPRIO = POSE_DIM
WRIST_CAMERAS = ("left_wrist", "right_wrist")


def synthetic_batch(rng: jax.Array, embodiment: int, batch: int, head_hw=(48, 64), wrist_hw=(48, 64),
                    chunk: int = CHUNK) -> dict:
  """Random arrays of the documented shapes and dtypes (tests, benchmarks, shape-first init)."""
  ks = jax.random.split(rng, 8)
  images = {"head": jax.random.randint(ks[0], (batch, *head_hw, 3), 0, 256, jnp.int32).astype(jnp.uint8)}
  out = {
      "proprio": jax.random.normal(ks[1], (batch, ROBOT_PROPRIO if embodiment == ROBOT else HAND_PROPRIO)),
      "pose_actions": jax.random.normal(ks[2], (batch, chunk, POSE_DIM)),
      "pose_mask": jnp.ones((batch, chunk, 2), bool),
      "embodiment": jnp.full((batch,), embodiment, jnp.int32),
  }
  if embodiment == ROBOT:
    for i, cam in enumerate(WRIST_CAMERAS):
      images[cam] = jax.random.randint(ks[3 + i], (batch, *wrist_hw, 3), 0, 256,
                                       jnp.int32).astype(jnp.uint8)
    out["joint_actions"] = jax.random.normal(ks[5], (batch, chunk, JOINT_DIM))
    out["joint_mask"] = jnp.ones((batch, chunk), bool)
  out["images"] = images
  return out


def batch_spec(embodiment: int, batch: int, head_hw, wrist_hw, chunk: int = CHUNK) -> dict:
  """`jax.ShapeDtypeStruct`s of a batch, for `jax.eval_shape` and sharding."""
  return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype),
                      jax.eval_shape(lambda: synthetic_batch(jax.random.key(0), embodiment, batch,
                                                             head_hw, wrist_hw, chunk)))


def as_numpy(batch: dict) -> dict:
  return jax.tree.map(np.asarray, batch)
