"""The scripted teleoperator as a policy, closed loop and replayed: a check of the rollout, and an
upper bound for the results tables. Any task: the env config picks the world and its teleoperator
(sim/worlds.py: BowlExpert, LaundryExpert, GroceriesExpert).

  expert = expert_policy(len(conds), env_cfg.episode_steps)   # acts every control step
  (r,), _ = rollout.evaluate(env_cfg, [expert], conds)        # r.actions: what it executed
  replayed = replay_policy(r.actions)                         # its chunks, open loop

`replay_policy` answers each inference with the chunk a dataset would store at that step (the
recorded 50 Hz stream's every 2nd target from now, policies.chunk_offsets), so the rollout executes
what the expert did, up to the 25 Hz -> 50 Hz interpolation of the odd steps. On the same
conditions it should score like the expert: a difference means the interpolation or the rollout
(timing, reset, execution) is wrong.

Both are policies of kind "replay" with equal parameter shapes, so they share one compiled program
(and may be evaluated side by side in one call). The teleoperator is seeded per episode with
fold_in(key, 1) of the condition's key, as robot_expert.episode seeds it from its own key.
"""

from __future__ import annotations

import numpy as np

from egomimic_jax.data import schema
from egomimic_jax.eval import conditions as cond_lib
from egomimic_jax.eval import policies, rollout
from egomimic_jax.sim import env as env_lib


def replay_policy(actions, name: str = "replay", chunk: int = schema.CHUNK,
                  closed_loop: bool = False) -> policies.Policy:
  """actions (N, T, 14): one stream per condition of the evaluation, indexed by episode."""
  actions = np.asarray(actions, np.float32)
  if actions.ndim != 3 or actions.shape[-1] != schema.JOINT_DIM:
    raise ValueError(f"replay_policy: actions {actions.shape}; expected (episodes, steps, 14)")
  spec = policies.PolicySpec(kind="replay", chunk=chunk)
  params = {"actions": actions, "closed_loop": np.asarray(closed_loop)}
  return policies.Policy(name, spec, params, dict(method="expert" if closed_loop else "replay"))


def expert_policy(episodes: int, steps: int, name: str = "expert") -> policies.Policy:
  """The scripted teleoperator of the evaluated task (sim/worlds.make_expert) acting every control
  step; `episodes` and `steps` size its (unused) stream so it stacks with replays of the same
  evaluation."""
  return replay_policy(np.zeros((episodes, steps, schema.JOINT_DIM), np.float32), name,
                       closed_loop=True)


def expert_actions(env_cfg: env_lib.EnvConfig, conds: cond_lib.Conditions, rcfg=None):
  """The teleoperator on every condition -> its rollout.PolicyResults; .actions (N, T, 14) is the
  stream it executed."""
  pol = expert_policy(len(conds), env_cfg.episode_steps)
  (r,), _ = rollout.evaluate(env_cfg, [pol], conds, rcfg or rollout.RolloutConfig())
  return r
