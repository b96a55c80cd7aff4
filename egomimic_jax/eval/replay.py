"""The teleoperator's own actions as a policy: a check of the rollout machinery, and an upper bound.

  expert = expert_actions(env_cfg, conds)                   # the scripted expert, closed loop
  policy = replay_policy(expert["actions"])                 # its chunks, replayed open loop

`replay_policy` answers each inference with the chunk a dataset would store at that step (the
recorded 50 Hz stream's every 2nd action from now, policies.chunk_offsets), so the rollout executes
what the expert did, up to the 25 Hz -> 50 Hz interpolation of the odd steps. On the same
conditions it should score like the expert: any difference is the interpolation or the rollout
(timing, reset, execution) being wrong.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from egomimic_jax.data import schema
from egomimic_jax.eval import conditions as cond_lib
from egomimic_jax.eval import policies
from egomimic_jax.sim import env as env_lib
from egomimic_jax.sim import robot_expert


def expert_actions(env_cfg: env_lib.EnvConfig, conds: cond_lib.Conditions,
                   expert_cfg: robot_expert.ExpertConfig = robot_expert.ExpertConfig()):
  """The expert's episode on every condition (env.reset(key, layout), expert seeded with
  fold_in(key, 1)) -> dict of numpy arrays: actions (N, T, 14) float32, points (N,) int,
  blowup (N,) bool, toy_pos, bowl_pos (N, 3) final world positions, qpos (N, 14) final joints.
  The conditions must split evenly over the devices (reset_fn shards them)."""
  from egomimic_jax.eval import rollout  # noqa: PLC0415 (rollout imports policies, as we do)
  from egomimic_jax.train import sharding  # noqa: PLC0415

  env = env_lib.make(env_cfg)
  expert = robot_expert.BowlExpert(env, expert_cfg)
  mesh = sharding.make_mesh()
  states = rollout.reset_fn(env_cfg, mesh)(conds.keys, jnp.asarray(conds.layouts))

  @jax.jit
  @jax.vmap
  def run(s, key):
    x = expert.init(s, jax.random.fold_in(key, 1))

    def body(c, _):
      s, x = c
      x, a = expert.act(x, s)
      return (env.step(s, a), x), a

    (s, _), actions = jax.lax.scan(body, (s, x), None, length=env_cfg.episode_steps)
    return dict(actions=actions, points=s.task.points, blowup=s.blowup,
                toy_pos=s.data.xpos[env.toy_body], bowl_pos=s.data.xpos[env.bowl_body],
                qpos=s.data.qpos[env.qadr14])

  return {k: np.asarray(v) for k, v in jax.device_get(run(states, conds.keys)).items()}


def replay_policy(actions, name: str = "replay", chunk: int = schema.CHUNK) -> policies.Policy:
  """actions (N, T, 14): one stream per condition of the evaluation, indexed by episode."""
  actions = np.asarray(actions, np.float32)
  if actions.ndim != 3 or actions.shape[-1] != schema.JOINT_DIM:
    raise ValueError(f"replay_policy: actions {actions.shape}; expected (episodes, steps, 14)")
  spec = policies.PolicySpec(kind="replay", chunk=chunk)
  return policies.Policy(name, spec, {"actions": actions}, dict(method="replay"))
