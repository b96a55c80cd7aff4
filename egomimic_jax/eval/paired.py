"""Paired comparisons of policies evaluated on the same episodes (host side, numpy).

One evaluation runs every policy on the same N episodes (placements, colors, light, seeds:
eval/conditions.py), so two policies are best compared episode by episode: much of the spread of
points between episodes is the scene's (an easy placement is easy for both), and the per-episode
difference removes it. For each pair of policies (a, b) and each metric:

  mean difference b - a over the N episodes, with a 95% percentile bootstrap interval of that mean
  (episodes resampled as pairs: intervals.bootstrap_mean of the differences);
  how many episodes b scored higher, how many a did (ties left out);
  the two-sided exact sign test of those counts (p of at least that lopsided a split of the
  untied episodes under "either is as likely to win"). For success (0/1 per episode) the sign
  test over the discordant episodes is McNemar's exact test.

The p values are per pair and not adjusted for the number of pairs a table holds.

  rows = compare(results, [report.episode_metrics(r) for r in results])  # numbers
  cells = markdown_rows(rows, labels)  # the same as formatted cells for report.md
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from egomimic_jax.eval import intervals

METRICS = ("points", "success")


def sign_test_p(wins: int, losses: int) -> float:
  """Two-sided exact sign test: P(a split of wins + losses fair coin tosses at least as uneven as
  this one). 1.0 when no episode differs."""
  if wins < 0 or losses < 0:
    raise ValueError(f"sign test of {wins} wins and {losses} losses: expected counts >= 0")
  n, k = wins + losses, min(wins, losses)
  if n == 0:
    return 1.0
  tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0 ** n
  return min(1.0, 2.0 * tail)


def difference(a, b, seed: int = 0) -> dict:
  """a, b: (N,) per-episode values of two policies on the same episodes -> dict(n, mean, lo, hi,
  b_better, a_better, p): b - a with its paired bootstrap interval and the sign test."""
  a = np.asarray(a, np.float64).reshape(-1)
  b = np.asarray(b, np.float64).reshape(-1)
  if a.shape != b.shape:
    raise ValueError(f"paired difference of {a.size} and {b.size} episodes: expected the same "
                     "episodes for both")
  d = b - a
  mean, lo, hi = intervals.bootstrap_mean(d, seed=seed)
  wins, losses = int((d > 0).sum()), int((d < 0).sum())
  return dict(n=int(d.size), mean=mean, lo=lo, hi=hi, b_better=wins, a_better=losses,
              p=sign_test_p(wins, losses))


def same_episodes(ra, rb) -> bool:
  """Whether two PolicyResults hold the same episodes: one task, equal counts and condition labels
  in the same order (what one evaluation gives every policy)."""
  return (ra.task == rb.task and len(ra.points) == len(rb.points)
          and tuple(ra.labels) == tuple(rb.labels))


def compare(results, episode_metrics: list[dict], metrics=METRICS) -> list[dict]:
  """results: PolicyResults; episode_metrics: their per-episode arrays with the blow-up rule
  applied (report.episode_metrics, one dict per result). Every pair (a, b) in the given order (a
  first) that holds the same episodes -> one row per pair and metric: a, b, metric and the fields
  of `difference` (b - a)."""
  if len(results) != len(episode_metrics):
    raise ValueError(f"{len(results)} results and {len(episode_metrics)} metric dicts: expected "
                     "one per result")
  rows = []
  pairs = itertools.combinations(zip(results, episode_metrics), 2)
  for (ra, ma), (rb, mb) in pairs:
    if not same_episodes(ra, rb):
      continue
    for key in metrics:
      rows.append(dict(a=ra.name, b=rb.name, metric=key,
                       **difference(np.asarray(ma[key], np.float64),
                                    np.asarray(mb[key], np.float64))))
  return rows


def markdown_rows(rows: list[dict], labels: dict | None = None) -> list[dict]:
  """Formatted cells of `compare`'s rows; labels: {policy name: shown name} (default the name).
  Points as a difference of means, success in percentage points (pp)."""
  labels = labels or {}
  out = []
  for r in rows:
    scale, fmt = (100.0, "{:+.0f}") if r["metric"] == "success" else (1.0, "{:+.2f}")
    cell = (f"{fmt.format(scale * r['mean'])} [{fmt.format(scale * r['lo'])}, "
            f"{fmt.format(scale * r['hi'])}]")
    out.append({"b - a": f"{labels.get(r['b'], r['b'])} - {labels.get(r['a'], r['a'])}",
                "metric": r["metric"] + (" (pp)" if r["metric"] == "success" else ""),
                "episodes": r["n"], "difference (95% CI)": cell, "b better": r["b_better"],
                "a better": r["a_better"], "sign test p": f"{r['p']:.3g}"})
  return out
