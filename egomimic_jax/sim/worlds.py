"""The simulated lab's three task worlds by name: their env configs, environments and teleoperators.

  cfg = worlds.env_config("laundry", episode_s=30.0, shirt_colors="heldout")
  env = worlds.make(cfg)                 # LaundryEnv (cached per config, like env.make)
  expert = worlds.make_expert(env)       # LaundryExpert
  worlds.task_of(cfg)                    # "laundry"

Every world has BowlEnv's API (`reset(rng, layout)`, `step`, `observe`, `done`, the 14-vector
action) and every teleoperator BowlExpert's (`init(state, rng)`, `act(x, state)`), so code that runs
episodes (the evaluation rollout, the replayed expert) is written once and chooses its world here.
"""

from __future__ import annotations

import dataclasses

from egomimic_jax.sim import env as env_lib
from egomimic_jax.sim import groceries_env, groceries_expert, laundry_env, laundry_expert
from egomimic_jax.sim import robot_expert

TASKS = ("bowl", "laundry", "groceries")
_CONFIGS = {"bowl": env_lib.EnvConfig, "laundry": laundry_env.LaundryEnvConfig,
            "groceries": groceries_env.GroceriesConfig}


def check_task(task: str) -> str:
  if task not in TASKS:
    raise ValueError(f"task {task!r}: expected one of {TASKS}")
  return task


def env_config(task: str, **fields) -> env_lib.EnvConfig:
  """The task's env config with `fields` set (episode_s, scene_variant, shirt_colors, ...); a field
  the task's config does not have is an error that names it."""
  cls = _CONFIGS[check_task(task)]
  known = {f.name for f in dataclasses.fields(cls)}
  bad = sorted(set(fields) - known)
  if bad:
    raise ValueError(f"{cls.__name__} ({task}) has no field {', '.join(bad)}; expected some of "
                     f"{sorted(known)}")
  return cls(**fields)


def task_of(cfg: env_lib.EnvConfig) -> str:
  """The task an env config belongs to (the subclasses first: both extend EnvConfig)."""
  if isinstance(cfg, laundry_env.LaundryEnvConfig):
    return "laundry"
  if isinstance(cfg, groceries_env.GroceriesConfig):
    return "groceries"
  if isinstance(cfg, env_lib.EnvConfig):
    return "bowl"
  raise TypeError(f"{type(cfg).__name__}: expected an env config of one of the tasks {TASKS}")


def make(cfg: env_lib.EnvConfig) -> env_lib.BowlEnv:
  """The environment of an env config of any task (cached per config)."""
  return {"bowl": env_lib.make, "laundry": laundry_env.make,
          "groceries": groceries_env.make}[task_of(cfg)](cfg)


def make_expert(env: env_lib.BowlEnv):
  """The scripted teleoperator of an environment's task, with its default settings."""
  task = task_of(env.cfg)
  if task == "laundry":
    return laundry_expert.LaundryExpert(env)
  if task == "groceries":
    return groceries_expert.GroceriesExpert(env)
  return robot_expert.BowlExpert(env)
