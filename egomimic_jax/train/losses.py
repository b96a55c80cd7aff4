"""Training losses: EgoMimic co-training (ACT/CVAE on robot + hand) and the MimicPlay baseline.

  L_robot = L1(pose) + L1(joints) + beta * KL        (L1(pose) dropped when the policy has no pose head)
  L_hand  = lambda * (L1(pose) + beta * KL)
  L       = L_robot + L_hand

L1 is the mean absolute error over valid elements only (pose_mask per arm, joint_mask per step);
KL(N(mu, exp(logvar)) || N(0, I)) is summed over latent dims and averaged over the batch, as in ACT.
Every loss returns (loss, metrics) with scalar metrics that stay on device.

The hand path calls the policy with embodiment=HAND, whose graph never contains the joint head or
the robot projections: hand data gives them exactly zero gradient by construction, not by a mask.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

import jax
import jax.numpy as jnp

from egomimic_jax.data.schema import HAND, ROBOT
from egomimic_jax.models import act as act_lib
from egomimic_jax.models import mimicplay as mimicplay_lib


@dataclasses.dataclass(frozen=True)
class LossConfig:
  """Loss weights. Any object with these attributes (e.g. a ConfigDict) can stand in."""
  kl_weight: float = 10.0   # beta; ACT's default
  hand_weight: float = 1.0  # lambda; the paper weighs both embodiments equally


def masked_l1(pred, target, mask):
  """Mean |pred - target| over elements where `mask` (broadcast to pred's shape) is True.

  Masked entries are selected away (not multiplied by 0) so NaN padding cannot leak in; an all-False
  mask gives 0.
  """
  mask = jnp.broadcast_to(mask, pred.shape)
  err = jnp.where(mask, jnp.abs(pred - target), 0.0)
  return err.sum() / jnp.maximum(mask.sum(), 1)


def kl_to_standard_normal(mu, logvar):
  """KL(N(mu, exp(logvar)) || N(0, I)) for (B, Z) inputs: sum over Z, mean over B."""
  kl = -0.5 * (1 + logvar - mu**2 - jnp.exp(logvar))
  return kl.sum(-1).mean()


def embodiment_loss(out: Mapping, batch: Mapping, embodiment: int, kl_weight: float):
  """Unweighted L1 + beta*KL of one embodiment's policy outputs -> (loss, metrics)."""
  name = act_lib.EMBODIMENT_NAMES[embodiment]
  metrics, loss = {}, 0.0
  if out["pose"] is not None:
    valid = act_lib.pose_valid(batch["pose_mask"])
    metrics["l1_pose"] = masked_l1(out["pose"], batch["pose_actions"], valid)
    loss += metrics["l1_pose"]
  if embodiment == ROBOT:
    metrics["l1_joints"] = masked_l1(out["joints"], batch["joint_actions"],
                                     batch["joint_mask"][..., None])
    loss += metrics["l1_joints"]
  if out["mu"] is not None:
    metrics["kl"] = kl_to_standard_normal(out["mu"], out["logvar"])
    loss += kl_weight * metrics["kl"]
  metrics["loss"] = loss
  return loss, {f"{name}/{k}": v for k, v in metrics.items()}


def cotrain_loss(params, policy: act_lib.ACTPolicy, robot_batch: Mapping, hand_batch: Mapping | None,
                 key: jax.Array, config: Any = LossConfig(), *, constants: Mapping | None = None,
                 train: bool = True):
  """EgoMimic loss L_robot + lambda * L_hand -> (loss, metrics).

  params: the 'params' collection (what is differentiated); constants: the other collections (the
  frozen-BN backbone's 'frozen'). hand_batch=None trains on robot data alone (the ACT baseline and
  the no-human ablation). train=False gives the deterministic validation loss (no dropout, z = mu).
  """
  variables = {"params": params, **(constants or {})}
  k_robot, k_hand = jax.random.split(key)

  def run(batch, embodiment, k):
    out = policy.apply(variables, batch, embodiment, train=train, posterior=True,
                       rngs=act_lib.rngs(k) if train else None)
    return embodiment_loss(out, batch, embodiment, config.kl_weight)

  loss, metrics = run(robot_batch, ROBOT, k_robot)
  if hand_batch is not None:
    hand_loss, hand_metrics = run(hand_batch, HAND, k_hand)
    loss = loss + config.hand_weight * hand_loss
    metrics.update(hand_metrics)
  metrics["loss"] = loss
  return loss, metrics


def planner_loss(params, planner: mimicplay_lib.Planner, batches: Mapping[int, Mapping],
                 config: Any = LossConfig(), *, constants: Mapping | None = None):
  """MimicPlay stage 1: GMM negative log-likelihood of each batch's coarse pose plan.

  batches: {ROBOT: batch, HAND: batch} (either may be absent); the hand term is weighted by
  config.hand_weight. The planner is deterministic, so no rng. -> (loss, metrics).
  """
  variables = {"params": params, **(constants or {})}
  loss, metrics = 0.0, {}
  for embodiment, batch in sorted(batches.items()):
    out = planner.apply(variables, batch)
    target, valid = mimicplay_lib.plan_targets(batch, planner.config.waypoints)
    nll = -mimicplay_lib.gmm_log_prob(out, target, valid).mean()
    metrics[f"{act_lib.EMBODIMENT_NAMES[embodiment]}/nll"] = nll
    loss += (config.hand_weight if embodiment == HAND else 1.0) * nll
  metrics["loss"] = loss
  return loss, metrics


def mimicplay_policy_loss(params, policy: act_lib.ACTPolicy, planner: mimicplay_lib.Planner,
                          planner_variables: Mapping, robot_batch: Mapping, key: jax.Array,
                          config: Any = LossConfig(), *, constants: Mapping | None = None,
                          train: bool = True):
  """MimicPlay stage 2: the low-level ACT on robot data, conditioned on the frozen planner's latent.

  Only `params` (the low-level policy's) are differentiated; the planner's variables come in as a
  separate argument and its latent is stop-gradiented, so they are untouched by this stage.
  """
  plan = mimicplay_lib.plan_latent(planner, planner_variables, robot_batch)
  variables = {"params": params, **(constants or {})}
  out = policy.apply(variables, robot_batch, ROBOT, train=train, posterior=True, plan=plan,
                     rngs=act_lib.rngs(key) if train else None)
  loss, metrics = embodiment_loss(out, robot_batch, ROBOT, config.kl_weight)
  metrics["loss"] = loss
  return loss, metrics
