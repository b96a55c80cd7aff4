"""The MimicPlay baseline as EgoMimic runs it: a GMM trajectory planner over a low-level ACT.

Stage 1, `Planner` (robot + hand data): ResNet18 on the head camera, global-average-pooled, with the
current 3D positions of both hands / end effectors, through an MLP whose output is the plan latent;
a GMM head on the latent predicts a coarse future trajectory (`waypoints` x (left xyz, right xyz), in
the current head-camera frame) with `modes` diagonal Gaussian components. Loss: GMM NLL
(`train.losses.planner_loss`).
Stage 2, the low-level policy (robot data): an `ACTPolicy` with `plan_token=True` whose extra token
is the frozen planner's latent (`plan_latent`, stop-gradiented); `train.losses.mimicplay_policy_loss`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping

import flax.linen as nn
import jax
import jax.numpy as jnp

from egomimic_jax.data.schema import POSE_DIM, ROBOT
from egomimic_jax.models.act import ACTConfig, pose_valid
from egomimic_jax.models.resnet import ResNet

_LOG_2PI = math.log(2 * math.pi)


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
  """Sizes of the MimicPlay planner; defaults follow MimicPlay (5 modes, 400-wide MLP)."""
  modes: int = 5
  waypoints: int = 10           # the 100-step pose chunk subsampled to this many steps
  mlp: tuple = (400, 400)       # the last width is the plan latent's size
  min_std: float = 1e-4         # floor on component scales (robomimic's GMM default)
  use_proprio: bool = True      # feed the current pose (the last 6 proprio entries) to the MLP
  backbone_widths: tuple = (64, 128, 256, 512)
  backbone_blocks: tuple = (2, 2, 2, 2)
  backbone_norm: str = "group"
  backbone_groups: int = 32
  dtype: str = "float32"

  def __post_init__(self):
    for f in ("mlp", "backbone_widths", "backbone_blocks"):
      object.__setattr__(self, f, tuple(getattr(self, f)))


def tiny_planner_config(**overrides) -> PlannerConfig:
  base = dict(mlp=(32, 32), backbone_widths=(8, 16), backbone_blocks=(1, 1), backbone_groups=8)
  return PlannerConfig(**{**base, **overrides})


def lowlevel_config(config: ACTConfig = ACTConfig()) -> ACTConfig:
  """The low-level policy: robot-only ACT on joint actions with one plan-latent token."""
  return dataclasses.replace(config, embodiments=(ROBOT,), predict_pose=False, plan_token=True)


class Planner(nn.Module):
  """__call__(batch) -> dict:
      means, scales  (B, modes, waypoints * 6)  per-component Gaussian (scales > 0)
      logits         (B, modes)                  mixture weights, unnormalized
      latent         (B, mlp[-1])                the plan latent that conditions the low-level ACT
  Works on robot and hand batches alike: both share the head camera and the 6-D current pose
  (robot proprio = 14 joints + 6 EEF positions, so its last 6 entries; hand proprio = 6).
  """
  config: PlannerConfig

  @nn.compact
  def __call__(self, batch: Mapping):
    c = self.config
    dt = jnp.dtype(c.dtype)
    f = ResNet(c.backbone_widths, c.backbone_blocks, c.backbone_norm, c.backbone_groups, dt,
               name="backbone")(batch["images"]["head"])
    x = f.mean(axis=(1, 2))
    if c.use_proprio:
      x = jnp.concatenate([x, batch["proprio"][:, -POSE_DIM:].astype(dt)], -1)
    for i, width in enumerate(c.mlp):
      x = nn.relu(nn.Dense(width, dtype=dt, name=f"mlp_{i}")(x))
    latent = x
    d = c.waypoints * POSE_DIM
    b = x.shape[0]
    means = nn.Dense(c.modes * d, dtype=dt, name="means")(x).reshape(b, c.modes, d)
    scales = nn.Dense(c.modes * d, dtype=dt, name="scales")(x).reshape(b, c.modes, d)
    logits = nn.Dense(c.modes, dtype=dt, name="logits")(x)
    return {"means": means.astype(jnp.float32),
            "scales": jax.nn.softplus(scales.astype(jnp.float32)) + c.min_std,
            "logits": logits.astype(jnp.float32), "latent": latent.astype(jnp.float32)}


def plan_targets(batch: Mapping, waypoints: int):
  """Coarse plan of a batch's pose chunk -> target (B, waypoints * 6), valid (B, waypoints * 6).

  Waypoint k is chunk step (k + 1) * T / waypoints - 1, so the last waypoint is the chunk's end.
  Invalid entries are zeroed and flagged (their hand was untracked or the episode had ended).
  """
  pose, mask = batch["pose_actions"], pose_valid(batch["pose_mask"])
  b, t, _ = pose.shape
  if t % waypoints:
    raise ValueError(f"chunk length {t} is not a multiple of waypoints {waypoints}")
  idx = jnp.arange(1, waypoints + 1) * (t // waypoints) - 1
  valid = mask[:, idx].reshape(b, -1)
  return jnp.where(valid, pose[:, idx].reshape(b, -1), 0.0), valid


def gmm_log_prob(out: Mapping, target, valid=None):
  """log p(target) under the planner's mixture -> (B,).

  Components are diagonal, so invalid dimensions are marginalized out exactly by leaving them out
  of each component's sum.
  """
  z = (target[:, None] - out["means"]) / out["scales"]
  per_dim = -0.5 * (z**2 + _LOG_2PI) - jnp.log(out["scales"])
  if valid is not None:
    per_dim = jnp.where(valid[:, None], per_dim, 0.0)
  return jax.nn.logsumexp(jax.nn.log_softmax(out["logits"]) + per_dim.sum(-1), axis=-1)


def most_likely_plan(out: Mapping, waypoints: int):
  """The mean of each example's most probable component -> (B, waypoints, 6)."""
  best = jnp.argmax(out["logits"], -1)
  means = jnp.take_along_axis(out["means"], best[:, None, None], 1)[:, 0]
  return means.reshape(means.shape[0], waypoints, POSE_DIM)


def plan_latent(planner: Planner, planner_variables: Mapping, batch: Mapping):
  """The frozen planner's latent for the low-level policy -> (B, mlp[-1]), no gradient."""
  return jax.lax.stop_gradient(planner.apply(planner_variables, batch)["latent"])

