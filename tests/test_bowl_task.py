"""Points logic of Continuous Object-in-Bowl on constructed states (no physics)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from egomimic_jax.sim import bowl_task

CFG = bowl_task.BowlTaskConfig(rest_steps=3)
RIM_R, RIM_Z, TOY_REST = 0.08, 0.05, 0.025
EYE = jnp.eye(3)
BOWL = jnp.array([0.4, -0.1, 0.0])
IN_BOWL = BOWL + jnp.array([0.01, 0.0, 0.03])
ON_TABLE = jnp.array([0.25, -0.3, TOY_REST])
ZERO = jnp.zeros(3)


@pytest.fixture(scope="module")
def update():
  return jax.jit(lambda s, toy, bowl, toy_v=ZERO, bowl_v=ZERO, rot=EYE: bowl_task.update(
      CFG, s, toy_pos=toy, toy_vel=toy_v, toy_rest_z=TOY_REST, bowl_pos=bowl, bowl_rot=rot,
      bowl_vel=bowl_v, rim_radius=RIM_R, rim_z=RIM_Z))


def run(update, frames, s=None):
  s = bowl_task.BowlTaskState.initial() if s is None else s
  for f in frames:
    s = update(s, *f)
  return s


def test_toy_resting_in_bowl_scores_once(update):
  s = run(update, [(IN_BOWL, BOWL)] * 10)
  assert int(s.points) == 1 and bool(s.filled)


def test_moving_toy_does_not_score(update):
  s = run(update, [(IN_BOWL, BOWL, jnp.array([0.3, 0, 0]))] * 10)
  assert int(s.points) == 0


def test_rest_needs_consecutive_steps(update):
  moving = (IN_BOWL, BOWL, jnp.array([0.3, 0, 0]))
  s = run(update, [(IN_BOWL, BOWL), (IN_BOWL, BOWL), moving] * 4)
  assert int(s.points) == 0


def test_full_cycle_fill_lift_dump(update):
  lifted_bowl = BOWL + jnp.array([0, 0, 0.12])
  frames = ([(IN_BOWL, BOWL)] * 4                                     # fill: +1
            + [(IN_BOWL + jnp.array([0, 0, 0.12]), lifted_bowl)] * 3  # lift with the toy inside
            + [(ON_TABLE, BOWL)] * 4)                                  # toy out, bowl back: +1
  s = run(update, frames)
  assert int(s.points) == 2 and int(s.n_filled) == 1 and int(s.n_emptied) == 1
  assert not bool(s.filled)
  # and again
  s = run(update, frames, s)
  assert int(s.points) == 4


def test_toy_out_without_lifting_bowl_is_not_a_dump(update):
  s = run(update, [(IN_BOWL, BOWL)] * 4 + [(ON_TABLE, BOWL)] * 6)
  assert int(s.points) == 1 and bool(s.filled)


def test_no_double_counting_while_held_in_bowl(update):
  s = run(update, [(IN_BOWL, BOWL)] * 50)
  assert int(s.points) == 1


def test_tilted_or_lifted_bowl_does_not_count_as_rest(update):
  tilt = jnp.array([[1.0, 0, 0], [0, 0.5, -0.866], [0, 0.866, 0.5]])
  s = run(update, [(IN_BOWL, BOWL, ZERO, ZERO, tilt)] * 10)
  assert int(s.points) == 0
  lifted = BOWL + jnp.array([0, 0, 0.1])
  s = run(update, [(lifted + jnp.array([0, 0, 0.03]), lifted)] * 10)
  assert int(s.points) == 0


def test_toy_in_bowl_geometry():
  f = jax.jit(bowl_task.toy_in_bowl)
  assert bool(f(IN_BOWL, BOWL, EYE, RIM_R, RIM_Z))
  assert not bool(f(BOWL + jnp.array([RIM_R + 0.01, 0, 0.03]), BOWL, EYE, RIM_R, RIM_Z))
  assert not bool(f(BOWL + jnp.array([0, 0, RIM_Z + 0.05]), BOWL, EYE, RIM_R, RIM_Z))


def test_vmaps_over_environments(update):
  states = jax.vmap(lambda _: bowl_task.BowlTaskState.initial())(jnp.arange(3))
  toys = jnp.stack([IN_BOWL, ON_TABLE, IN_BOWL])
  f = jax.vmap(lambda s, t: bowl_task.update(CFG, s, toy_pos=t, toy_vel=ZERO, toy_rest_z=TOY_REST,
                                             bowl_pos=BOWL, bowl_rot=EYE, bowl_vel=ZERO,
                                             rim_radius=RIM_R, rim_z=RIM_Z))
  for _ in range(4):
    states = f(states, toys)
  np.testing.assert_array_equal(np.asarray(states.points), [1, 0, 1])
