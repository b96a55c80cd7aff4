"""Constructed bowl-task evaluation results for the report tests (no simulation)."""

import numpy as np

from egomimic_jax.eval import policies, rollout


def bowl_results(name, method, points, blowup=None, labels=None):
  """One policy's bowl episodes: the toy was put in on every odd point, the bowl emptied on every
  even one; labels default to conditions a, b, c in turn."""
  n = len(points)
  points = np.asarray(points)
  metrics = dict(success=points >= 2, filled=points >= 1, emptied=points >= 2,
                 n_filled=(points + 1) // 2, n_emptied=points // 2)
  return rollout.PolicyResults(
      name=name, meta=dict(method=method), spec=policies.PolicySpec(kind="replay"),
      points=points, blowup=np.zeros(n, bool) if blowup is None else np.asarray(blowup),
      qpos=np.zeros((n, 14)), labels=tuple(labels or ["a", "b", "c"] * (n // 3)), videos=[],
      task="bowl", metrics=metrics)
