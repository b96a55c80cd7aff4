"""experiments/coverage.py: evaluation placements against the demonstrations' (bowl task)."""

import jax
import numpy as np
import pytest

from egomimic_jax.eval import conditions
from egomimic_jax.sim import env as env_lib
from experiments import coverage


@pytest.fixture(scope="module")
def demo_placements():
  keys = conditions.collection_keys(0, np.arange(3))[0]
  return keys, coverage.placements(keys)


def test_placements_are_where_reset_puts_the_objects(demo_placements):
  keys, got = demo_placements
  env = env_lib.make()
  reset = jax.jit(env.reset)  # what collection resets to (eagerly it takes minutes)
  for i in range(len(keys)):
    qpos = np.asarray(reset(keys[i]).data.qpos)
    np.testing.assert_allclose(got[i, 0], qpos[env.bowl_qadr:env.bowl_qadr + 2], atol=1e-6)
    np.testing.assert_allclose(got[i, 1], qpos[env.toy_qadr:env.toy_qadr + 2], atol=1e-6)


def test_grid_placements_stand_on_the_cells():
  cond = conditions.make(9, layout="grid")
  got = coverage.placements(cond.keys, cond.layouts)
  np.testing.assert_allclose(got, conditions.BOWL_GRID.cells, atol=1e-6)


def test_nearest_takes_the_farther_object():
  ref = np.array([[[0.0, 0.0], [0.5, 0.0]], [[0.3, 0.0], [0.5, 0.1]]])
  pts = np.array([[[0.04, 0.0], [0.5, 0.03]]])  # bowl 4 cm from ref 0, toy 3 cm
  idx, dist = coverage.nearest(pts, ref)
  assert idx.tolist() == [0] and dist[0] == pytest.approx(0.04)
  assert coverage.within(pts, ref, 0.05).tolist() == [1]
  assert coverage.within(pts, ref, 0.04).tolist() == [0]


def test_report_on_the_collected_scenes_finds_each_demonstration(tmp_path):
  csv_path = tmp_path / "episodes.csv"
  csv_path.write_text("policy,episode,points\np,0,2\np,1,0\np,2,0\n")
  r = coverage.report(3, 0, "collected", 0, 3, coverage.read_scores(csv_path, 3))
  assert [e["nearest_demo"] for e in r["per_episode"]] == [0, 1, 2]
  assert r["nearest_m"]["max"] == pytest.approx(0.0, abs=1e-9)
  assert r["policies"]["p"]["scored"] == 1
  assert any("p: scored in 1 episodes" in line for line in coverage.summary_lines(r))


def test_bad_scores_name_the_file_and_what_was_expected(tmp_path):
  bad = tmp_path / "scores.csv"
  bad.write_text("name,points\na,1\n")
  with pytest.raises(ValueError, match="scores.csv: expected the columns policy, episode"):
    coverage.read_scores(bad, 1)
  short = tmp_path / "short.csv"
  short.write_text("policy,episode,points\na,0,1\n")
  with pytest.raises(ValueError, match=r"short.csv: policy a has episodes \[0\].*expected 0..2"):
    coverage.read_scores(short, 3)
