"""env_map.map_envs: per-environment functions over (P, E) in blocks equal one vmap over all."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from egomimic_jax.eval import env_map


def _f(s):
  """A per-environment function with a pytree in and out and a non-trivial body."""
  x = s["x"]
  return {"y": jnp.sin(x) * s["k"], "n": jnp.sum(x ** 2)}


def _tree(p, e):
  rng = np.random.default_rng(0)
  return {"x": jnp.asarray(rng.normal(size=(p, e, 3, 2)), jnp.float32),
          "k": jnp.asarray(rng.normal(size=(p, e)), jnp.float32)}


@pytest.mark.parametrize("p,e,chunk,shards", [(2, 6, 4, 1), (1, 8, 3, 2), (3, 4, 1, 1), (2, 4, 0, 1),
                                              (2, 4, 64, 1)])
def test_map_envs_equals_one_vmap(p, e, chunk, shards):
  tree = _tree(p, e)
  want = jax.vmap(jax.vmap(_f))(tree)
  got = jax.jit(lambda t: env_map.map_envs(_f, t, chunk, shards))(tree)
  for k in want:
    assert got[k].shape == want[k].shape
    np.testing.assert_allclose(got[k], want[k], rtol=1e-6)


def test_block_size_divides_and_bounds():
  assert env_map.block_size(6, 2, 4) == 2
  assert env_map.block_size(8, 1, 3) == 2
  assert env_map.block_size(7, 1, 4) == 1  # a prime count falls back to one at a time
  assert env_map.block_size(512, 2, 32) == 16
  assert env_map.block_size(4, 8, 4) == 1  # more policies than the chunk: still one env


def test_map_envs_rejects_uneven_shards():
  with pytest.raises(ValueError, match="do not split over 2 devices"):
    env_map.map_envs(_f, _tree(1, 5), 1, 2)
