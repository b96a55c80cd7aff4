"""Shared tiny training configs for the train tests (one compiled step per program, reused).

methods.compiled_step caches by program, so tests across modules that use `config()` with the same
method share one compilation.
"""

from experiments.configs import bowl


def config(method: str = "egomimic_no_human", steps: int = 4, **train):
  c = bowl.get_config("smoke")
  c.method = method
  c.train.steps = steps
  c.train.planner_steps = steps
  c.train.log_every = 2
  c.train.checkpoint_every = 2
  c.train.async_checkpoints = False
  c.train.tensorboard = False
  c.data.source = "synthetic"  # the smoke variant's "sim" would collect and build datasets
  c.train.update(train)
  return c
