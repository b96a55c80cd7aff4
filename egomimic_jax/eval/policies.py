"""Policies in the evaluation loop: a static spec, stackable parameters, one predict function.

  policy = from_checkpoint("runs/egomimic")          # a run folder or one stage's checkpoints
  chunk = predict(policy.spec, policy.params, obs)   # (E, chunk, 14) joint targets, unnormalized

A `Policy` is (name, spec, params, meta). The spec is static and hashable: the model config, the
image sizes it was trained on, its visual mode (masking.VISUAL_MODES), its chunk length. Params are
arrays only: the Flax variables and the normalization statistics the policy was trained with, so two
policies of one spec differ in arrays alone and can be stacked on a leading policy axis and run in
one program (`predict_stacked`). Policies whose specs differ (another architecture, image size,
visual mode, chunk) cannot share that axis: `group` sorts them into one group per spec and the
rollout compiles one program per group. Loaded ACT-kind policies are kept in their inference form
(`inference_form`): ACT, EgoMimic without and with human data differ only in parts that z = 0
inference on the robot never runs, so they share one spec, and a Table I evaluation compiles one
program for the three of them.

Kinds:
  act        ACTPolicy (egomimic, egomimic_no_human, act and the ablations), joint head, z = 0
  mimicplay  the low-level ACT conditioned on the frozen planner's latent of the same head image
  replay     no network: returns a recorded action stream's chunk (eval/replay.py), for tests and
             as an upper bound (the teleoperator's own actions replayed open loop)

Observation (one batch of E environments of one policy), as eval/observation.py makes it:
  images  {"head": (E, H, W, 3) uint8, "left_wrist"/"right_wrist": (E, h, w, 3) uint8}, visual
          mode applied; absent for a spec with head_hw None
  proprio (E, 20) float32 unnormalized: 14 joints + both TCPs (m) in the head-camera frame
  t       (E,) int32 control step; episode (E,) int32 the episode's index in the evaluation
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from egomimic_jax.data import batch_overlay, chunking, normalization, schema
from egomimic_jax.models import act as act_lib
from egomimic_jax.models import mimicplay as mimicplay_lib

KINDS = ("act", "mimicplay", "replay")


@dataclasses.dataclass(frozen=True)
class PolicySpec:
  """What one compiled rollout program is specialized to (hashable)."""
  kind: str
  act: act_lib.ACTConfig | None = None
  planner: mimicplay_lib.PlannerConfig | None = None
  head_hw: tuple | None = None  # None: the policy reads no images (replay)
  wrist_hw: tuple | None = None  # None: no wrist cameras
  visual_mode: str = "no_line_no_mask"
  chunk: int = schema.CHUNK

  def __post_init__(self):
    if self.kind not in KINDS:
      raise ValueError(f"PolicySpec.kind={self.kind!r}: expected one of {KINDS}")
    for f in ("head_hw", "wrist_hw"):
      if getattr(self, f) is not None:
        object.__setattr__(self, f, tuple(int(x) for x in getattr(self, f)))
    batch_overlay.fields_needed(self.visual_mode)  # raises on an unknown mode


@dataclasses.dataclass(frozen=True)
class Policy:
  """name: how reports call it; params: arrays (stackable); meta: where it came from (method,
  checkpoint, step, ...; JSON-able)."""
  name: str
  spec: PolicySpec
  params: Any
  meta: dict = dataclasses.field(default_factory=dict)


def chunk_offsets(chunk: int) -> np.ndarray:
  """(chunk,) int32 control steps (50 Hz) of each chunk step after the observation: a chunk always
  covers the 4 s horizon (chunking.ROBOT_HORIZON_S); a shorter one keeps every (100 // chunk)-th
  stored step, as the loader subsamples (data/loader.py)."""
  stored = np.arange(chunk) * schema.CHUNK // chunk
  return (chunking.ROBOT_STRIDE * stored).astype(np.int32)


# ---- normalization ------------------------------------------------------------------------------

def _gaussian(stats: dict, key: str, dim: int, where: str):
  g = stats.get(key)
  if g is None:
    raise ValueError(f"{where}: normalization statistics have no field {key!r} (have "
                     f"{sorted(stats)})")
  mean, std = np.asarray(g["mean"], np.float32), np.asarray(g["std"], np.float32)
  if mean.shape != (dim,) or std.shape != (dim,):
    raise ValueError(f"{where}: statistics of {key!r} have shapes {mean.shape}, {std.shape}; "
                     f"expected ({dim},)")
  return mean, std


def norm_arrays(robot_stats: dict, action_norm: bool = True, where: str = "checkpoint") -> dict:
  """A checkpoint's meta['norm_stats']['robot'] (NormStats JSON, or a synthetic source's
  {field: {mean, std}}) -> {proprio_mean, proprio_std (20,), joint_mean, joint_std (14,)} float32.
  Joint actions stay as predicted (mean 0, std 1) when the policy was trained without action
  normalization (config.data.action_norm False or statistics of mode no_action_norm)."""
  mode = "gaussian"
  if "format" in robot_stats:
    s = normalization.NormStats.from_json(robot_stats)
    mode = s.mode
    robot_stats = {k: {"mean": g.mean, "std": g.std} for k, g in s.fields.items()}
  pm, ps = _gaussian(robot_stats, "proprio", schema.ROBOT_PROPRIO, where)
  if action_norm and mode != "no_action_norm":
    jm, js = _gaussian(robot_stats, "joint_actions", schema.JOINT_DIM, where)
  else:
    jm, js = np.zeros(schema.JOINT_DIM, np.float32), np.ones(schema.JOINT_DIM, np.float32)
  return dict(proprio_mean=pm, proprio_std=ps, joint_mean=jm, joint_std=js)


IDENTITY_NORM = dict(proprio_mean=np.zeros(schema.ROBOT_PROPRIO, np.float32),
                     proprio_std=np.ones(schema.ROBOT_PROPRIO, np.float32),
                     joint_mean=np.zeros(schema.JOINT_DIM, np.float32),
                     joint_std=np.ones(schema.JOINT_DIM, np.float32))


# ---- predict ------------------------------------------------------------------------------------

def predict(spec: PolicySpec, params, obs: dict):
  """One policy on a batch of E environments -> (E, chunk, 14) float32 joint targets (rad, gripper
  m), unnormalized. Pure; vmap over a leading policy axis of `params` for stacked policies."""
  if spec.kind == "replay":
    actions = params["actions"]  # (N, T, 14) recorded streams of every episode
    idx = obs["t"][:, None] + jnp.asarray(chunk_offsets(spec.chunk))[None]
    idx = jnp.minimum(idx, actions.shape[1] - 1)
    return actions[obs["episode"][:, None], idx]
  norm = params["norm"]
  batch = {"images": obs["images"],
           "proprio": (obs["proprio"] - norm["proprio_mean"]) / norm["proprio_std"]}
  variables = dict(params["variables"])
  plan = None
  if spec.kind == "mimicplay":
    planner = mimicplay_lib.Planner(spec.planner)
    plan = mimicplay_lib.plan_latent(planner, variables.pop("planner"), batch)
  out = act_lib.ACTPolicy(spec.act).apply(variables, batch, schema.ROBOT, train=False, plan=plan)
  return out["joints"] * norm["joint_std"] + norm["joint_mean"]


POLICY_BATCHING = ("map", "vmap")


def predict_stacked(spec: PolicySpec, params, obs: dict, batching: str = "map"):
  """P stacked policies, each on its own E environments: params with a leading policy axis
  (`stack`), obs leaves (P, E, ...) -> (P, E, chunk, 14).

  batching "map": one policy after another (`lax.map`), each a batch of E, so every convolution
  stays an ordinary one. "vmap": all at once; XLA then turns each convolution into a grouped one
  (feature_group_count = P, images of the P policies stacked on the channel axis), which is
  the same arithmetic but a different kernel, and on GPUs a slower one to tune and to run. At the
  batch sizes an evaluation uses (E in the hundreds) one policy's batch fills the device already.
  """
  if batching not in POLICY_BATCHING:
    raise ValueError(f"policy batching {batching!r}: expected one of {POLICY_BATCHING}")
  one = lambda p, o: predict(spec, p, o)
  if batching == "vmap":
    return jax.vmap(one)(params, obs)
  return jax.lax.map(lambda po: one(*po), (params, obs))


# ---- loading ------------------------------------------------------------------------------------

def inference_form(act_cfg: act_lib.ACTConfig, variables: dict, head_hw, wrist_hw,
                   where: str = "policy") -> tuple[act_lib.ACTConfig, dict]:
  """(config, variables) of what `predict` runs: robot only, joint head only, no CVAE encoder.

  Training-only parts (the pose head, the hand's projections, the CVAE encoder over action chunks,
  whose input width depends on the pose head) are dropped, so policies of different methods but
  one backbone, transformer and image size have equal specs and stackable parameters. predict()
  gives the same chunks in either form (z = 0: the CVAE encoder is never run at inference).
  Raises naming the leaf when `variables` lack a parameter the form needs or have another shape.
  """
  cfg = act_lib.act_baseline_config(act_cfg)
  needed = _inference_variables(cfg, tuple(head_hw), None if wrist_hw is None else tuple(wrist_hw))

  def keep(tree, abstract, path):
    if not isinstance(abstract, Mapping):
      if np.shape(tree) != tuple(abstract.shape):
        raise ValueError(f"{where}: variable {path} has shape {np.shape(tree)}, the policy's "
                         f"inference form expects {tuple(abstract.shape)}")
      return tree
    if not isinstance(tree, Mapping):
      raise ValueError(f"{where}: variable {path} is a leaf, expected a collection")
    missing = sorted(set(abstract) - set(tree))
    if missing:
      raise ValueError(f"{where}: variables have no {path}/{missing[0]} (the policy's inference "
                       "form needs it)")
    return {k: keep(tree[k], a, f"{path}/{k}") for k, a in abstract.items()}

  out = dict(variables)
  for collection, abstract in needed.items():
    out[collection] = keep(variables.get(collection, {}), abstract, collection)
  return cfg, out


@functools.lru_cache(maxsize=16)
def _inference_variables(cfg: act_lib.ACTConfig, head_hw: tuple, wrist_hw: tuple | None) -> dict:
  """The abstract variables (ShapeDtypeStructs) of the inference form's module: traced once per
  architecture and image size, not once per loaded policy."""
  batch = schema.batch_spec(schema.ROBOT, 1, head_hw, wrist_hw, cfg.chunk)
  return jax.eval_shape(lambda b: act_lib.ACTPolicy(cfg).init(jax.random.key(0), b, schema.ROBOT,
                                                             train=False), batch)


def stage_dir(path) -> pathlib.Path:
  """A run folder (experiments.cotrain's workdir) or one stage's checkpoint folder -> the stage
  folder that holds the deployable policy: checkpoints/lowlevel (MimicPlay) or
  checkpoints/policy."""
  path = pathlib.Path(path)
  if (path / "checkpoints").is_dir():
    for stage in ("lowlevel", "policy"):
      if (path / "checkpoints" / stage).is_dir():
        return path / "checkpoints" / stage
    have = sorted(p.name for p in (path / "checkpoints").iterdir())
    raise FileNotFoundError(f"{path}/checkpoints: no 'policy' or 'lowlevel' stage (found {have}); "
                            "a MimicPlay run needs its second stage trained")
  if path.is_dir() and any(p.name.isdigit() for p in path.iterdir()):
    return path
  raise FileNotFoundError(f"{path}: expected a run folder with checkpoints/ or a stage folder with "
                          "numbered checkpoint steps")


def latest_step(path) -> int | None:
  """The newest numbered checkpoint of a run folder's deployable stage (stage_dir), read from the
  folder names alone (what from_checkpoint loads by default); None where there is none."""
  try:
    sdir = stage_dir(path)
  except FileNotFoundError:
    return None
  steps = [int(p.name) for p in sdir.iterdir() if p.name.isdigit() and p.is_dir()]
  return max(steps) if steps else None


def _deployed(config, stage: str, module, variables, norm: dict, where: str):
  """(spec, params) of a trained stage's module and variables as the evaluation runs them."""
  from egomimic_jax.train import methods  # noqa: PLC0415

  d = config.data
  kind = "mimicplay" if stage == "lowlevel" else "act"
  act_cfg = module.config
  if kind == "act":
    act_cfg, variables = inference_form(act_cfg, variables, tuple(d.head_hw),
                                        tuple(d.wrist_hw) if act_cfg.wrist_cameras else None,
                                        where=where)
  spec = PolicySpec(kind=kind, act=act_cfg,
                    planner=methods.planner_config(config) if kind == "mimicplay" else None,
                    head_hw=tuple(d.head_hw),
                    wrist_hw=tuple(d.wrist_hw) if act_cfg.wrist_cameras else None,
                    visual_mode=batch_overlay.visual_mode(d.mask, d.line), chunk=act_cfg.chunk)
  return spec, {"variables": jax.tree.map(np.asarray, variables), "norm": norm}


def untrained(config, name: str = "untrained") -> Policy:
  """A cotrain config's policy as its final checkpoint would load, with zero weights and identity
  normalization: the same spec and parameter shapes, for compiling its evaluation ahead of
  training (experiments.evaluate.compile_programs). Any method, MimicPlay included."""
  from egomimic_jax.train import checkpoint, methods  # noqa: PLC0415

  config = methods.resolve(config)
  stage = methods.stages(config)[-1].name
  module, abstract = checkpoint.policy_abstract(config, stage)
  variables = jax.tree.map(lambda a: np.zeros(a.shape, a.dtype), abstract.variables())
  spec, params = _deployed(config, stage, module, variables, dict(IDENTITY_NORM), name)
  return Policy(name, spec, params, dict(method=config.method, task=config.get("task", "")))


def from_checkpoint(path, name: str | None = None, step: int | None = None) -> Policy:
  """The policy of a training run, with its own normalization statistics and visual mode."""
  from egomimic_jax.train import checkpoint  # noqa: PLC0415 (orbax only when loading)
  import ml_collections  # noqa: PLC0415

  sdir = stage_dir(path)
  module, variables, meta = checkpoint.load_policy(sdir, step)
  if meta["stage"] == "planner":
    raise ValueError(f"{sdir}: a MimicPlay planner alone is not a policy; give the run folder")
  config = ml_collections.ConfigDict(meta["config"])
  d = config.data
  if "robot" not in meta["norm_stats"]:
    raise ValueError(f"{sdir}: meta['norm_stats'] has no 'robot' statistics")
  norm = norm_arrays(meta["norm_stats"]["robot"], bool(d.action_norm), where=str(sdir))
  spec, params = _deployed(config, meta["stage"], module, variables, norm, str(sdir))
  info = dict(method=config.method, task=config.get("task", ""), checkpoint=str(sdir),
              step=int(meta["step"]), seed=int(config.seed), data_source=d.source,
              visual_mode=spec.visual_mode, robot_dataset=d.get("robot_dataset", ""),
              hand_dataset=d.get("hand_dataset", ""))
  return Policy(name or pathlib.Path(path).name, spec, params, info)


def from_config(config, key, name: str = "init") -> Policy:
  """An untrained policy of a cotrain config's method (benchmarks): random weights, identity
  normalization. MimicPlay is not supported (its planner is a stage of its own)."""
  from egomimic_jax.train import methods  # noqa: PLC0415

  config = methods.resolve(config)
  if methods.get(config.method).model == "mimicplay":
    raise ValueError("from_config: mimicplay needs a trained planner; load a checkpoint instead")
  d = config.data
  act_cfg = methods.act_config(config)
  batches = {e: jax.tree.map(lambda s: jnp.zeros((1,) + s.shape[1:], s.dtype),
                             schema.batch_spec(e, 1, tuple(d.head_hw), tuple(d.wrist_hw), d.chunk))
             for e in act_cfg.embodiments}
  variables = jax.jit(lambda k: act_lib.init_variables(act_lib.ACTPolicy(act_cfg), k, batches))(key)
  wrist_hw = tuple(d.wrist_hw) if act_cfg.wrist_cameras else None
  act_cfg, variables = inference_form(act_cfg, variables, tuple(d.head_hw), wrist_hw)
  spec = PolicySpec(kind="act", act=act_cfg, head_hw=tuple(d.head_hw), wrist_hw=wrist_hw,
                    visual_mode=batch_overlay.visual_mode(d.mask, d.line), chunk=act_cfg.chunk)
  return Policy(name, spec, {"variables": jax.tree.map(np.asarray, variables),
                             "norm": dict(IDENTITY_NORM)}, dict(method=config.method))


# ---- groups -------------------------------------------------------------------------------------

def group(policies) -> list[tuple[PolicySpec, list[int]]]:
  """[(spec, indices into policies)], one entry per distinct spec, in order of first appearance."""
  out: dict[PolicySpec, list[int]] = {}
  for i, p in enumerate(policies):
    out.setdefault(p.spec, []).append(i)
  return list(out.items())


def stack(params_list):
  """Params of policies of one spec -> one pytree with a leading policy axis (P, ...). Raises
  naming the first leaf whose shape differs (the spec should have prevented it)."""
  first = jax.tree_util.tree_flatten_with_path(params_list[0])[0]
  for j, p in enumerate(params_list[1:], 1):
    other = jax.tree.leaves(p)
    for (path, a), b in zip(first, other):
      if np.shape(a) != np.shape(b):
        raise ValueError(f"policy {j}: parameter {jax.tree_util.keystr(path)} has shape "
                         f"{np.shape(b)}, policy 0 {np.shape(a)}: not stackable")
  return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *params_list)
