"""Paired comparisons of policies on the same episodes (eval/paired.py) and their report files."""

import csv

import numpy as np
import pytest

from bowl_results import bowl_results
from egomimic_jax.eval import paired, report


@pytest.mark.parametrize("wins,losses", [(0, 0), (1, 0), (11, 6), (0, 9), (20, 20), (3, 40)])
def test_sign_test_matches_the_binomial_test(wins, losses):
  stats = pytest.importorskip("scipy.stats", reason="scipy (the dev extra) is the reference")
  want = 1.0 if wins + losses == 0 else stats.binomtest(wins, wins + losses).pvalue
  assert paired.sign_test_p(wins, losses) == pytest.approx(want, rel=1e-12)
  assert paired.sign_test_p(wins, losses) == paired.sign_test_p(losses, wins)


def test_sign_test_refuses_negative_counts():
  with pytest.raises(ValueError, match="-1 wins"):
    paired.sign_test_p(-1, 3)


def test_difference_removes_what_the_episodes_share():
  rng = np.random.default_rng(0)
  scene = rng.integers(0, 6, 45).astype(float)  # how easy each episode's placement is
  a, b = scene, scene + 1.0
  d = paired.difference(a, b)
  assert d["mean"] == d["lo"] == d["hi"] == 1.0  # the same shift in every episode: no spread
  assert d["b_better"] == 45 and d["a_better"] == 0 and d["p"] < 1e-12
  # the unpaired intervals of the two means overlap although every episode favors b
  assert report.intervals.bootstrap_mean(b)[1] < report.intervals.bootstrap_mean(a)[2]
  with pytest.raises(ValueError, match="44 and 45 episodes"):
    paired.difference(a[:44], b)


def test_compare_pairs_in_order_with_blowups_as_failures():
  act = bowl_results("act", "act", [0, 2, 0, 0, 1, 0])
  ego = bowl_results("ego", "egomimic", [2, 2, 6, 0, 0, 4], blowup=[False] * 5 + [True])
  # other episodes: not paired with either
  other = bowl_results("other", "act", [1, 1, 1], labels=["x", "y", "z"])
  rs = [act, ego, other]
  rows = paired.compare(rs, [report.episode_metrics(r) for r in rs])
  assert [(r["a"], r["b"], r["metric"]) for r in rows] == [("act", "ego", "points"),
                                                           ("act", "ego", "success")]
  pts, suc = rows
  # per episode ego - act: 2, 0, 6, 0, -1, 0 (the blow-up scores 0, not 4)
  assert pts["mean"] == pytest.approx(7 / 6) and pts["lo"] <= pts["mean"] <= pts["hi"]
  assert (pts["b_better"], pts["a_better"]) == (2, 1)
  assert pts["p"] == pytest.approx(1.0)
  # success: ego 1, 1, 1, 0, 0, 0; act 0, 1, 0, 0, 0, 0 -> two discordant episodes for ego
  assert (suc["b_better"], suc["a_better"]) == (2, 0) and suc["p"] == pytest.approx(0.5)
  assert suc["mean"] == pytest.approx(2 / 6)
  cells = paired.markdown_rows(rows, {"act": "ACT", "ego": "EgoMimic"})
  assert cells[0]["b - a"] == "EgoMimic - ACT"
  assert cells[0]["difference (95% CI)"].startswith("+1.17 [")
  assert cells[1]["metric"] == "success (pp)"
  assert cells[1]["difference (95% CI)"].startswith("+33 [")


def test_report_writes_the_pairs(tmp_path):
  results = [bowl_results("act_s0", "act", [0, 1, 2, 0, 0, 3]),
             bowl_results("ego_s0", "egomimic", [4, 6, 5, 2, 6, 4])]
  paths = report.write(tmp_path, results, dict(scene="default", episodes=6))
  with open(paths["paired"]) as f:
    rows = list(csv.DictReader(f))
  assert [(r["a"], r["b"], r["metric"]) for r in rows] == [("act_s0", "ego_s0", "points"),
                                                           ("act_s0", "ego_s0", "success")]
  assert float(rows[0]["mean"]) == pytest.approx(21 / 6) and rows[0]["b_better"] == "6"
  page = paths["report"].read_text()
  assert "## Paired differences (same episodes)" in page and "| ego_s0 - act_s0 |" in page
  one = report.write(tmp_path, results[:1], dict(scene="default", episodes=6))  # same folder
  assert "paired" not in one and not (tmp_path / "paired.csv").exists()
