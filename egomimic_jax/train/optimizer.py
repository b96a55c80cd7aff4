"""AdamW with the paper's learning-rate schedule and global-norm gradient clipping.

EgoMimic trains with AdamW at lr 5e-5 under robomimic's "linear" schedule with decay factor 1,
i.e. a constant rate; `decay_factor` < 1 decays linearly to lr * decay_factor by the last step.
An optional linear warmup from 0 precedes it. Weight decay is decoupled (AdamW) and applies to every entry of
`params`; the frozen collection is not in `params`, so it is never decayed or updated.
"""

from __future__ import annotations

import dataclasses

import optax


@dataclasses.dataclass(frozen=True)
class OptimizerConfig:
  """Any object with these attributes (e.g. a ConfigDict) converts via `from_config`."""
  lr: float = 5e-5
  weight_decay: float = 1e-4
  b1: float = 0.9
  b2: float = 0.999
  warmup_steps: int = 0
  decay_factor: float = 1.0   # final lr = lr * decay_factor; 1.0 is constant (the paper)
  clip_norm: float = 10.0     # global gradient norm; 0 disables clipping

  @classmethod
  def from_config(cls, c) -> "OptimizerConfig":
    return cls(**{f.name: getattr(c, f.name) for f in dataclasses.fields(cls) if f.name in c})


def schedule(config: OptimizerConfig, total_steps: int) -> optax.Schedule:
  """Linear warmup to config.lr, then linear to lr * decay_factor at total_steps."""
  main = optax.linear_schedule(config.lr, config.lr * config.decay_factor,
                               max(total_steps - config.warmup_steps, 1))
  if not config.warmup_steps:
    return main
  warmup = optax.linear_schedule(0.0, config.lr, config.warmup_steps)
  return optax.join_schedules([warmup, main], [config.warmup_steps])


def make(config: OptimizerConfig, total_steps: int) -> optax.GradientTransformation:
  parts = [optax.clip_by_global_norm(config.clip_norm)] if config.clip_norm else []
  parts.append(optax.adamw(schedule(config, total_steps), b1=config.b1, b2=config.b2,
                           weight_decay=config.weight_decay))
  return optax.chain(*parts)
