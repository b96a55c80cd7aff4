"""The scripted bowl-task teleoperator: a pure, batchable policy that scores through contact physics."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from egomimic_jax.sim import env as env_lib
from egomimic_jax.sim import robot_expert


@pytest.fixture(scope="module")
def env():
  return env_lib.make()


def test_act_is_jittable_and_vmappable(env):
  ex = robot_expert.BowlExpert(env)
  keys = jax.random.split(jax.random.key(0), 2)

  @jax.jit
  @jax.vmap
  def first_actions(k):
    k1, k2 = jax.random.split(k)
    s = env.reset(k1)
    x = ex.init(s, k2)
    x, a = ex.act(x, s)
    x, a2 = ex.act(x, s.replace(t=s.t + 1))
    return a, a2, x.phase

  a, a2, phase = first_actions(keys)
  assert a.shape == (2, 14) and np.all(np.isfinite(a)) and np.all(np.isfinite(a2))
  assert np.all(np.asarray(phase) == robot_expert.PHASE["toy_above"])
  # The left arm stays at home; the right gripper command is within range.
  np.testing.assert_allclose(a[:, :7], np.broadcast_to(env.home_q14[:7], (2, 7)), atol=1e-6)
  assert np.all((a[:, 13] >= robot_expert.CLOSED - 1e-6) & (a[:, 13] <= robot_expert.OPEN + 1e-6))


@pytest.mark.slow
def test_short_episode_scores(env):
  """Twelve seconds of one MJX episode: the first fill (and usually the first dump) happens."""
  ex = robot_expert.BowlExpert(env)

  @jax.jit
  def rollout(k):
    s, _ = robot_expert.episode(env, ex, k, 600)
    return s.task.points, s.blowup

  points, blowup = rollout(jax.random.key(3))
  assert not bool(blowup)
  assert int(points) >= 1
