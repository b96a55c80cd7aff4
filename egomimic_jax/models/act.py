"""The EgoMimic policy: ACT (a CVAE over action chunks) shared by the robot and the human.

Encoder tokens: [style z, proprio, (plan), visual tokens of the head camera (+ both wrist cameras for
the robot)]. Image tokens are the ResNet layer4 cells after a 1x1 projection, with a 2D sine position
embedding per camera plus a learned camera embedding (ACT shares one position map across cameras, so
without it the transformer cannot tell cameras apart); the non-image tokens get learned position
embeddings. 100 learned queries attend through the decoder; its LAST layer feeds the heads.

Only shallow parts are embodiment-specific: the proprio projection and the CVAE's proprio and action
projections (robot actions: joints + poses; hand: poses). The pose head (left xyz, right xyz per step)
is shared by both embodiments; the joint head exists for the robot only and is never called on a hand
batch, so hand data cannot reach it even through a zero-weighted loss.

Training (`train=True`): the CVAE encoder reads [CLS, proprio, action chunk] from the batch and z is
sampled from N(mu, exp(logvar)); inference (`train=False`): z = 0, no dropout, deterministic. RNG
streams: "dropout" and "latent" (`rngs(key)` makes both).
"""

from __future__ import annotations

import dataclasses
from typing import Mapping

import flax.linen as nn
import jax
import jax.numpy as jnp

from egomimic_jax.data.schema import CHUNK, HAND, JOINT_DIM, POSE_DIM, ROBOT, WRIST_CAMERAS
from egomimic_jax.models.resnet import ResNet
from egomimic_jax.models.transformer import Decoder, Encoder, sine_position_1d, sine_position_2d

EMBODIMENT_NAMES = {ROBOT: "robot", HAND: "hand"}
CAMERAS = ("head",) + WRIST_CAMERAS
# torch's nn.Embedding initialization, which ACT's learned embeddings use.
_embed_init = nn.initializers.normal(1.0)


@dataclasses.dataclass(frozen=True)
class ACTConfig:
  """Sizes and switches of `ACTPolicy`; defaults are the paper's. `ACTConfig(**config_dict)` works."""
  hidden: int = 512
  heads: int = 8
  ff: int = 3200
  enc_layers: int = 4
  dec_layers: int = 7
  cvae_layers: int = 4          # ACT's CVAE encoder has as many layers as the main encoder
  dropout: float = 0.1
  latent: int = 32
  chunk: int = CHUNK
  pre_norm: bool = False        # ACT: post-norm (normalize_before=False)
  embodiments: tuple = (ROBOT, HAND)
  predict_pose: bool = True     # False with embodiments=(ROBOT,): the ACT baseline (joints only)
  wrist_cameras: bool = True
  camera_embedding: bool = True
  plan_token: bool = False      # one more token from a conditioning vector (MimicPlay's plan latent)
  backbone_widths: tuple = (64, 128, 256, 512)
  backbone_blocks: tuple = (2, 2, 2, 2)
  backbone_norm: str = "group"  # "frozen_bn" to load ImageNet weights (torch_import)
  backbone_groups: int = 32
  dtype: str = "float32"        # compute dtype ("bfloat16" on accelerators); params stay float32

  def __post_init__(self):
    for f in ("embodiments", "backbone_widths", "backbone_blocks"):
      object.__setattr__(self, f, tuple(getattr(self, f)))  # ConfigDicts hand back lists
    unknown = set(self.embodiments) - set(EMBODIMENT_NAMES)
    if unknown or not self.embodiments:
      raise ValueError(f"embodiments must be a non-empty subset of {EMBODIMENT_NAMES}, got "
                       f"{self.embodiments}")
    if not self.predict_pose and ROBOT not in self.embodiments:
      raise ValueError("predict_pose=False leaves only the robot joint head: embodiments needs ROBOT")
    if self.hidden % 4 or self.hidden % self.heads:
      raise ValueError(f"hidden {self.hidden} must divide by 4 (2D sine) and by heads {self.heads}")


def tiny_config(**overrides) -> ACTConfig:
  """A CPU-test-sized policy (hidden 32, 1-2 layers, 2-stage 8/16-wide ResNet: stride 8)."""
  base = dict(hidden=32, heads=4, ff=64, enc_layers=1, dec_layers=2, cvae_layers=1, latent=8,
              backbone_widths=(8, 16), backbone_blocks=(1, 1), backbone_groups=8)
  return ACTConfig(**{**base, **overrides})


def act_baseline_config(config: ACTConfig = ACTConfig()) -> ACTConfig:
  """The ACT baseline: robot data only, joint actions only (no pose head, no hand parts)."""
  return dataclasses.replace(config, embodiments=(ROBOT,), predict_pose=False)


def rngs(key: jax.Array) -> dict:
  """The rng streams a training-mode apply needs."""
  dropout, latent = jax.random.split(key)
  return {"dropout": dropout, "latent": latent}


def _require(batch: Mapping, key: str, embodiment: int):
  node = batch
  for k in key.split("/"):
    if k not in node:
      raise KeyError(f"{EMBODIMENT_NAMES[embodiment]} batch has no {key!r} (see data/schema.py)")
    node = node[k]
  return node


def pose_valid(pose_mask):
  """(B, T, 2) per-arm mask -> (B, T, 6) per-coordinate mask (left xyz, right xyz)."""
  return jnp.repeat(pose_mask, POSE_DIM // 2, axis=-1)


class ACTPolicy(nn.Module):
  """__call__(batch, embodiment, train, posterior=None, plan=None) -> dict:
      pose    (B, chunk, 6) float32, or None when predict_pose=False
      joints  (B, chunk, 14) float32 for ROBOT, None for HAND
      mu, logvar  (B, latent) from the CVAE encoder, or None at inference
  `embodiment` is a static Python int (schema.ROBOT / HAND): each gets its own compiled graph.
  `posterior` (default: `train`) runs the CVAE encoder on the batch's actions; with train=False it
  uses z = mu (deterministic validation losses). `plan` (B, P) is required iff config.plan_token.
  """
  config: ACTConfig

  def setup(self):
    c = self.config
    dt = jnp.dtype(c.dtype)
    enc = dict(hidden=c.hidden, heads=c.heads, ff=c.ff, dropout=c.dropout, pre_norm=c.pre_norm,
               dtype=dt)
    names = [EMBODIMENT_NAMES[e] for e in c.embodiments]
    self.backbone = ResNet(c.backbone_widths, c.backbone_blocks, c.backbone_norm, c.backbone_groups,
                           dt)
    self.input_proj = nn.Conv(c.hidden, (1, 1), dtype=dt)
    if c.camera_embedding:
      self.camera_embed = self.param("camera_embed", _embed_init, (len(CAMERAS), c.hidden))
    self.token_pos_embed = self.param("token_pos_embed", _embed_init, (2 + c.plan_token, c.hidden))
    self.query_embed = self.param("query_embed", _embed_init, (c.chunk, c.hidden))
    self.proprio_proj = {n: nn.Dense(c.hidden, dtype=dt) for n in names}
    self.plan_proj = nn.Dense(c.hidden, dtype=dt) if c.plan_token else None
    self.encoder = Encoder(c.enc_layers, **enc)
    self.decoder = Decoder(c.dec_layers, **enc)
    self.pose_head = nn.Dense(POSE_DIM, dtype=dt) if c.predict_pose else None
    self.joint_head = nn.Dense(JOINT_DIM, dtype=dt) if ROBOT in c.embodiments else None
    # CVAE encoder q(z | proprio, actions), used in training only.
    self.cls_embed = self.param("cls_embed", _embed_init, (1, c.hidden))
    self.cvae_proprio_proj = {n: nn.Dense(c.hidden, dtype=dt) for n in names}
    self.cvae_action_proj = {n: nn.Dense(c.hidden, dtype=dt) for n in names}
    self.cvae_encoder = Encoder(c.cvae_layers, **enc)
    self.latent_proj = nn.Dense(2 * c.latent, dtype=dt)
    self.latent_out_proj = nn.Dense(c.hidden, dtype=dt)

  def cameras(self, embodiment: int) -> tuple[str, ...]:
    wrist = embodiment == ROBOT and self.config.wrist_cameras
    return CAMERAS if wrist else CAMERAS[:1]

  def _visual_tokens(self, batch, embodiment):
    """-> tokens (B, N, D), positions (N, D) over every camera's feature cells."""
    cams = self.cameras(embodiment)
    images = [_require(batch, f"images/{cam}", embodiment) for cam in cams]
    b = images[0].shape[0]
    # Cameras of one resolution share a backbone call: one larger batch beats several small ones.
    by_shape = {}
    for i, im in enumerate(images):
      by_shape.setdefault(im.shape[1:], []).append(i)
    feats = [None] * len(cams)
    for idx in by_shape.values():
      f = self.backbone(jnp.concatenate([images[i] for i in idx], 0))
      for n, i in enumerate(idx):
        feats[i] = f[n * b:(n + 1) * b]
    tokens, pos = [], []
    for cam, f in zip(cams, feats):
      f = self.input_proj(f)
      _, h, w, d = f.shape
      p = jnp.asarray(sine_position_2d(h, w, d)).reshape(h * w, d)
      if self.config.camera_embedding:
        p = p + self.camera_embed[CAMERAS.index(cam)]
      tokens.append(f.reshape(b, h * w, d))
      pos.append(p)
    return jnp.concatenate(tokens, 1), jnp.concatenate(pos, 0)

  def _cvae_actions(self, batch, embodiment):
    """-> actions (B, T, A) with invalid entries zeroed, step validity (B, T)."""
    parts, valid = [], []
    if embodiment == ROBOT:
      joint_mask = _require(batch, "joint_mask", embodiment)
      parts.append(jnp.where(joint_mask[..., None], _require(batch, "joint_actions", embodiment), 0))
      valid.append(joint_mask)
    if self.config.predict_pose:
      pose_ok = pose_valid(_require(batch, "pose_mask", embodiment))
      parts.append(jnp.where(pose_ok, _require(batch, "pose_actions", embodiment), 0))
      valid.append(pose_ok.any(-1))
    return jnp.concatenate(parts, -1), jnp.stack(valid, -1).any(-1)

  def _posterior(self, batch, embodiment, train):
    """CVAE encoder over [CLS, proprio, action chunk] -> mu, logvar (B, latent)."""
    name = EMBODIMENT_NAMES[embodiment]
    actions, valid = self._cvae_actions(batch, embodiment)
    b, t = valid.shape
    if t != self.config.chunk:
      raise ValueError(f"{name} batch has action chunks of {t} steps, the policy predicts "
                       f"{self.config.chunk} (config.chunk)")
    proprio = self.cvae_proprio_proj[name](_require(batch, "proprio", embodiment))
    x = jnp.concatenate([jnp.broadcast_to(self.cls_embed, (b, 1, self.config.hidden)).astype(
        proprio.dtype), proprio[:, None], self.cvae_action_proj[name](actions)], 1)
    key_mask = jnp.concatenate([jnp.ones((b, 2), bool), valid], 1)
    pos = jnp.asarray(sine_position_1d(t + 2, self.config.hidden))[None]
    cls = self.cvae_encoder(x, pos, key_mask, train=train)[:, 0]
    mu, logvar = jnp.split(self.latent_proj(cls).astype(jnp.float32), 2, axis=-1)
    return mu, logvar

  def __call__(self, batch, embodiment: int, train: bool = False, posterior: bool | None = None,
               plan=None):
    c = self.config
    if embodiment not in c.embodiments:
      raise ValueError(f"embodiment {embodiment} is not in this policy's {c.embodiments}")
    posterior = train if posterior is None else posterior
    name = EMBODIMENT_NAMES[embodiment]
    proprio = _require(batch, "proprio", embodiment)
    b = proprio.shape[0]
    if posterior:
      mu, logvar = self._posterior(batch, embodiment, train)
      z = mu
      if train:
        z = z + jnp.exp(0.5 * logvar) * jax.random.normal(self.make_rng("latent"), mu.shape)
    else:
      mu = logvar = None
      z = jnp.zeros((b, c.latent), jnp.float32)
    extra = [self.latent_out_proj(z), self.proprio_proj[name](proprio)]
    if c.plan_token:
      if plan is None:
        raise ValueError("this policy has plan_token=True: pass plan=(B, P)")
      extra.append(self.plan_proj(plan))
    elif plan is not None:
      raise ValueError("plan given to a policy built without plan_token")
    img_tokens, img_pos = self._visual_tokens(batch, embodiment)
    tokens = jnp.concatenate([jnp.stack(extra, 1).astype(img_tokens.dtype), img_tokens], 1)
    pos = jnp.concatenate([self.token_pos_embed, img_pos], 0)[None]
    memory = self.encoder(tokens, pos, train=train)
    queries = jnp.zeros((b, c.chunk, c.hidden), memory.dtype)
    h = self.decoder(queries, memory, self.query_embed[None], pos, train=train)
    pose = self.pose_head(h).astype(jnp.float32) if c.predict_pose else None
    joints = self.joint_head(h).astype(jnp.float32) if embodiment == ROBOT else None
    return {"pose": pose, "joints": joints, "mu": mu, "logvar": logvar}

  def init_all(self, batches: Mapping[int, Mapping], plan=None):
    """Runs every embodiment in `batches` ({ROBOT: batch, HAND: batch}) so all parameters exist."""
    return {e: self(b, e, train=True, plan=plan) for e, b in batches.items()}


def init_variables(policy: ACTPolicy, key: jax.Array, batches: Mapping[int, Mapping], plan=None) -> dict:
  """Variables ({'params'} and, for a frozen-BN backbone, {'frozen'}) for every embodiment given.

  Works under `jax.eval_shape` with `schema.batch_spec` batches for shape-first init.
  """
  k_params, k_rest = jax.random.split(key)
  return policy.init({"params": k_params, **rngs(k_rest)}, batches, plan, method=ACTPolicy.init_all)
