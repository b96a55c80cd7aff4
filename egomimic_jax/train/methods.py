"""The paper's methods as config switches: which model, which stages, which data each one trains on.

  egomimic           ACT/CVAE co-trained on robot + hand (pose head shared, joint head robot-only)
  egomimic_no_human  the same policy trained on robot data alone (hand_batch=None)
  act                the ACT baseline: robot only, joint actions only
  mimicplay          two stages: a GMM planner on robot + hand, then a low-level ACT on robot data
                     conditioned on the frozen planner's latent
  no_line            egomimic; data.line=False  (mask without the red line)
  no_line_no_mask    egomimic; data.line=False, data.mask=False (raw images)
  no_action_norm     egomimic; data.action_norm=False (actions and proprio not z-scored)
  no_hand_data       the ablation table's robot-only row (trained like egomimic_no_human)

The data ablations change data flags only (data.mask, data.line, data.action_norm, data.hand); the
model and loss are egomimic's. The dataset loader is what honours them (which overlay it draws
on the head images, whether it normalizes); the synthetic source ignores them. A flag the user
sets explicitly wins over the method's value (the default None means "the method decides").
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import ml_collections

from egomimic_jax.data.schema import HAND, ROBOT
from egomimic_jax.models import act as act_lib
from egomimic_jax.models import mimicplay as mimicplay_lib
from egomimic_jax.train import augment, losses, optimizer, step as step_lib
from egomimic_jax.train.state import TrainState, split_variables

DATA_FLAGS = ("hand", "mask", "line", "action_norm")


@dataclasses.dataclass(frozen=True)
class Method:
  model: str                   # "egomimic" | "act" | "mimicplay"
  hand: bool = True            # trains on hand data
  mask: bool = True
  line: bool = True
  action_norm: bool = True


METHODS = {
    "egomimic": Method("egomimic"),
    "egomimic_no_human": Method("egomimic", hand=False),
    "act": Method("act", hand=False),
    "mimicplay": Method("mimicplay"),
    "no_line": Method("egomimic", line=False),
    "no_line_no_mask": Method("egomimic", line=False, mask=False),
    "no_action_norm": Method("egomimic", action_norm=False),
    "no_hand_data": Method("egomimic", hand=False),
}


@dataclasses.dataclass(frozen=True)
class Stage:
  """One optimization problem of a method (MimicPlay has two; the others one)."""
  name: str                    # "policy" | "planner" | "lowlevel"; also the checkpoint subfolder
  uses_hand: bool
  steps: int


def get(name: str) -> Method:
  if name not in METHODS:
    raise ValueError(f"config.method={name!r}: expected one of {', '.join(METHODS)}")
  return METHODS[name]


def resolve(config: ml_collections.ConfigDict) -> ml_collections.FrozenConfigDict:
  """A frozen copy with the method's data flags and the compute dtype filled in.

  The run reads only this copy (and writes it to config.json and every checkpoint), so what was
  trained is exactly what is recorded.
  """
  method = get(config.method)
  c = ml_collections.ConfigDict(config.to_dict())
  for flag in DATA_FLAGS:
    if c.data.get(flag) is None:
      c.data[flag] = getattr(method, flag)
  if c.model.dtype == "auto":
    # bf16 compute with f32 params where the hardware has fast bf16 matmuls; f32 on CPU.
    c.model.dtype = "float32" if jax.default_backend() == "cpu" else "bfloat16"
  return ml_collections.FrozenConfigDict(c)


def stages(config) -> list[Stage]:
  method = get(config.method)
  if method.model == "mimicplay":
    return [Stage("planner", method.hand and config.data.hand, config.train.planner_steps),
            Stage("lowlevel", False, config.train.steps)]
  return [Stage("policy", method.hand and config.data.hand, config.train.steps)]


def _fields(cls, c) -> dict:
  names = {f.name for f in dataclasses.fields(cls)}
  return {k: v for k, v in dict(c).items() if k in names}


def act_config(config) -> act_lib.ACTConfig:
  """The ACTConfig of the method's policy (for MimicPlay: its low-level policy)."""
  base = act_lib.ACTConfig(**_fields(act_lib.ACTConfig, config.model), chunk=config.data.chunk)
  model = get(config.method).model
  if model == "act":
    return act_lib.act_baseline_config(base)
  if model == "mimicplay":
    return mimicplay_lib.lowlevel_config(base)
  if not config.data.hand:
    return dataclasses.replace(base, embodiments=(ROBOT,))  # no hand parameters to leave untrained
  return base


def planner_config(config) -> mimicplay_lib.PlannerConfig:
  m = config.model
  shared = {k: m[k] for k in ("backbone_widths", "backbone_blocks", "backbone_norm",
                              "backbone_groups", "dtype")}
  return mimicplay_lib.PlannerConfig(**_fields(mimicplay_lib.PlannerConfig, m.planner), **shared)


def loss_config(config) -> losses.LossConfig:
  return losses.LossConfig(**_fields(losses.LossConfig, config.loss))


@dataclasses.dataclass(frozen=True)
class StageProgram:
  """Everything hashable that defines a stage's compiled step (the key of the step cache)."""
  stage: str
  act: act_lib.ACTConfig | None
  planner: mimicplay_lib.PlannerConfig | None
  loss: losses.LossConfig
  opt: optimizer.OptimizerConfig
  jitter: augment.JitterConfig
  total_steps: int


def program(config, stage: Stage) -> StageProgram:
  jitter = augment.JitterConfig.from_config(config.train.color_jitter)
  if not config.train.color_jitter.enabled:
    jitter = augment.JitterConfig(0.0, 0.0, 0.0, 0.0)
  return StageProgram(
      stage=stage.name,
      act=None if stage.name == "planner" else act_config(config),
      planner=planner_config(config) if stage.name in ("planner", "lowlevel") else None,
      loss=loss_config(config), opt=optimizer.OptimizerConfig.from_config(config.train.optimizer),
      jitter=jitter,
      total_steps=stage.steps)


def modules(p: StageProgram):
  """-> (the module this stage trains, the planner module or None)."""
  planner = mimicplay_lib.Planner(p.planner) if p.planner is not None else None
  if p.stage == "planner":
    return planner, planner
  return act_lib.ACTPolicy(p.act), planner


def make_init_fn(p: StageProgram, batches: dict):
  """init_fn(key, planner_variables=None) -> TrainState, traceable (eval_shape, jit).

  batches: {ROBOT: spec, HAND: spec} (ShapeDtypeStructs suffice). For the low-level stage the
  trained planner's variables (an argument, not a closure: they would be baked into the program)
  become constants of the state, so its checkpoint is self-contained.
  """
  module, planner = modules(p)
  tx = optimizer.make(p.opt, p.total_steps)

  def init_fn(key, planner_variables=None):
    # Parameter shapes do not depend on the batch size: initialize on one example of each.
    batches_ = {e: jax.tree.map(lambda x: jax.numpy.zeros((1, *x.shape[1:]), x.dtype), b)
                for e, b in batches.items()}
    if p.stage == "planner":
      variables = module.init(key, batches_[ROBOT])
    else:
      plan = None
      if p.stage == "lowlevel":
        plan = jax.eval_shape(functools.partial(mimicplay_lib.plan_latent, planner),
                              planner_variables, batches_[ROBOT])
        plan = jax.numpy.zeros(plan.shape, plan.dtype)
      want = {e: batches_[e] for e in p.act.embodiments}
      variables = act_lib.init_variables(module, key, want, plan)
    params, constants = split_variables(variables)
    if p.stage == "lowlevel":
      constants = {**constants, "planner": planner_variables}
    return TrainState.create(params, tx, constants)

  return init_fn


def make_loss_fn(p: StageProgram):
  module, planner = modules(p)

  def policy_loss(params, constants, robot_batch, hand_batch, key):
    return losses.cotrain_loss(params, module, robot_batch, hand_batch, key, p.loss,
                               constants=constants)

  def planner_loss(params, constants, robot_batch, hand_batch, key):
    del key  # the planner is deterministic
    batches = {ROBOT: robot_batch}
    if hand_batch is not None:
      batches[HAND] = hand_batch
    return losses.planner_loss(params, module, batches, p.loss, constants=constants)

  def lowlevel_loss(params, constants, robot_batch, hand_batch, key):
    del hand_batch  # robot data only; None by construction
    constants = dict(constants)
    planner_variables = constants.pop("planner")
    return losses.mimicplay_policy_loss(params, module, planner, planner_variables, robot_batch,
                                        key, p.loss, constants=constants)

  return {"policy": policy_loss, "planner": planner_loss, "lowlevel": lowlevel_loss}[p.stage]


@functools.lru_cache(maxsize=16)
def compiled_step(p: StageProgram, out_sharding=None):
  """The jitted step of a stage, cached so repeated runs in one process (tests, sweeps, resume)
  reuse one compilation."""
  tx = optimizer.make(p.opt, p.total_steps)
  fn = step_lib.make_step_fn(make_loss_fn(p), tx, p.jitter,
                             optimizer.schedule(p.opt, p.total_steps))
  return step_lib.jit_step(fn, out_sharding)

