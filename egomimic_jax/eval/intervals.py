"""Confidence intervals for evaluation results (numpy, host side).

  bootstrap_mean(points)        -> (mean, lo, hi)   percentile bootstrap of the mean, 95%
  wilson(successes, n)          -> (rate, lo, hi)   Wilson score interval of a proportion, 95%

Why these two: mean points per episode are bounded, discrete and skewed (a policy that scores 0 or 6
most of the time), so a normal interval is a poor fit at 45 episodes and the bootstrap makes no
shape assumption; for success rates near 0 or 1 the Wald interval collapses to a point, while
Wilson's stays inside [0, 1] with close to nominal coverage even at small n.
"""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np


def z_value(confidence: float = 0.95) -> float:
  """Two-sided standard normal quantile: 1.959964 for 0.95."""
  if not 0 < confidence < 1:
    raise ValueError(f"confidence {confidence}: expected a value in (0, 1)")
  return NormalDist().inv_cdf(0.5 + confidence / 2)


def wilson(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float, float]:
  """(rate, lo, hi): the Wilson score interval of `successes` in `n` trials. n = 0 gives
  (nan, 0, 1): no information."""
  if n < 0 or not 0 <= successes <= n:
    raise ValueError(f"wilson: {successes} successes in {n} trials")
  if n == 0:
    return math.nan, 0.0, 1.0
  z = z_value(confidence)
  p = successes / n
  den = 1 + z * z / n
  center = (p + z * z / (2 * n)) / den
  half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
  # At 0 or n successes the bounds are exactly 0 or 1; floating point can miss by an ulp.
  lo = 0.0 if successes == 0 else max(0.0, center - half)
  hi = 1.0 if successes == n else min(1.0, center + half)
  return p, lo, hi


def bootstrap_mean(values, confidence: float = 0.95, resamples: int = 10_000,
                   seed: int = 0) -> tuple[float, float, float]:
  """(mean, lo, hi): the percentile bootstrap interval of the mean of `values` (1-D). Seeded, so a
  report is reproducible; resampled in blocks to bound memory. Empty input gives nans."""
  x = np.asarray(values, np.float64).reshape(-1)
  if x.size == 0:
    return math.nan, math.nan, math.nan
  rng = np.random.default_rng(seed)
  means = np.empty(resamples)
  block = max(1, 2 ** 22 // x.size)
  for s in range(0, resamples, block):
    k = min(block, resamples - s)
    means[s:s + k] = x[rng.integers(0, x.size, (k, x.size))].mean(1)
  a = (1 - confidence) / 2
  lo, hi = np.quantile(means, [a, 1 - a])
  return float(x.mean()), float(lo), float(hi)
