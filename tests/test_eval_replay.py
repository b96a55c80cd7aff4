"""The rollout executes what a policy says: the expert's chunks, replayed, score like the expert.

One 6 s episode on each of three grid cells (the expert's first fill takes about 5 s). The expert
(closed loop) and its replay run in one compiled replay program; the reset program is shared with
test_eval_smoke.py (same number of environments).
"""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from egomimic_jax.eval import conditions, replay, rollout
from egomimic_jax.sim import env as env_lib
from egomimic_jax.train import sharding

# About 100 s of MJX compilation on 2 cores: run with `-m slow` (the smoke evaluation in
# test_eval_smoke.py covers the rollout program in the default run).
pytestmark = pytest.mark.slow

ENV = env_lib.EnvConfig(episode_s=6.0)
RCFG = rollout.RolloutConfig(segment_s=6.0)


@pytest.fixture(scope="module")
def conds():
  return conditions.make(3, seed=0, layout="grid")


@pytest.fixture(scope="module")
def expert(conds):
  return replay.expert_actions(ENV, conds, RCFG)


@pytest.fixture(scope="module")
def replayed(conds, expert):
  pol = replay.replay_policy(expert.actions)
  results, info = rollout.evaluate(ENV, [pol], conds, RCFG)
  return results[0], info


def test_reset_places_objects_at_the_layout(conds):
  env = env_lib.make(ENV)
  s = rollout.reset_fn(ENV, sharding.make_mesh())(conds.keys, jnp.asarray(conds.layouts))
  np.testing.assert_allclose(np.asarray(s.data.xpos[:, env.bowl_body, :2]), conds.layouts[:, 0],
                             atol=1e-5)
  np.testing.assert_allclose(np.asarray(s.data.xpos[:, env.toy_body, :2]), conds.layouts[:, 1],
                             atol=1e-5)


def test_replay_scores_like_the_expert(expert, replayed):
  r, info = replayed
  assert expert.actions.shape == (3, ENV.episode_steps, 14)
  assert not expert.blowup.any() and not r.blowup.any()
  assert expert.points.sum() >= 2  # the episodes are long enough to score
  # Dropping the toy into the bowl is chaotic: float differences of the odd steps' interpolation
  # can bounce it out in one run and not the other, so scores agree in total, not per episode.
  assert abs(int(r.points.sum()) - int(expert.points.sum())) <= 1
  # The replay executed the expert's stream: exactly at even steps, interpolated at odd ones.
  e = expert.actions
  np.testing.assert_allclose(r.actions[:, ::2], e[:, ::2], atol=1e-6)
  np.testing.assert_allclose(r.actions[:, 1:-1:2], (e[:, :-2:2] + e[:, 2::2]) / 2, atol=1e-5)
  # ... which is off the expert's own odd step by at most one step of its joint-speed limit.
  np.testing.assert_allclose(r.actions, e, atol=4.0 / ENV.control_hz)
  np.testing.assert_allclose(r.qpos[:, 7:13], expert.qpos[:, 7:13], atol=0.05)
  assert info["robot_s"] == pytest.approx(3 * ENV.episode_s)


def test_one_program_runs_expert_and_replay(expert, replayed):
  pol = replay.replay_policy(expert.actions)
  prog = rollout.program(env_lib.make(ENV), pol.spec, RCFG, None)
  assert prog.infer._cache_size() == 1 and prog.advance._cache_size() == 1


def test_fused_segments_compute_what_split_periods_do(conds, expert, replayed):
  """programs="fused" (a segment's periods in one program) against the default "split" (two
  programs per period): the same executed targets and final joints."""
  fused_cfg = dataclasses.replace(RCFG, programs="fused")
  results, _ = rollout.evaluate(ENV, [replay.replay_policy(expert.actions)], conds, fused_cfg)
  r, split = results[0], replayed[0]
  np.testing.assert_allclose(r.actions, split.actions, atol=1e-5)
  np.testing.assert_allclose(r.qpos, split.qpos, atol=1e-3)
  prog = rollout.program(env_lib.make(ENV), r.spec, fused_cfg, None)
  assert prog.fused._cache_size() == 1 and prog.infer._cache_size() == 0
  with pytest.raises(ValueError, match="RolloutConfig.programs='one'"):
    rollout.RolloutConfig(programs="one")
