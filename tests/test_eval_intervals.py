"""Confidence intervals of the evaluation reports against known values."""

import numpy as np
import pytest

from egomimic_jax.eval import intervals


def test_z_value():
  assert intervals.z_value(0.95) == pytest.approx(1.959964, abs=1e-6)
  assert intervals.z_value(0.90) == pytest.approx(1.644854, abs=1e-6)


@pytest.mark.parametrize("k,n,lo,hi", [
    # Wilson (1927) score intervals at 95%, as tabulated (e.g. Newcombe 1998, Table I; R's
    # prop.test(correct=FALSE)).
    (8, 10, 0.4902, 0.9433),
    (0, 10, 0.0, 0.2775),
    (10, 10, 0.7225, 1.0),
    (1, 29, 0.0061, 0.1718),
    (81, 263, 0.2553, 0.3662),
    (15, 148, 0.0624, 0.1605),
])
def test_wilson_known_values(k, n, lo, hi):
  rate, a, b = intervals.wilson(k, n)
  assert rate == pytest.approx(k / n)
  assert a == pytest.approx(lo, abs=1e-4)
  assert b == pytest.approx(hi, abs=1e-4)


def test_wilson_matches_scipy():
  stats = pytest.importorskip("scipy.stats")
  for k, n in [(3, 45), (22, 45), (44, 45), (7, 9)]:
    ci = stats.binomtest(k, n).proportion_ci(0.95, method="wilson")
    _, lo, hi = intervals.wilson(k, n)
    assert (lo, hi) == pytest.approx((ci.low, ci.high), abs=1e-9)


def test_wilson_edges():
  assert np.isnan(intervals.wilson(0, 0)[0])
  assert intervals.wilson(0, 0)[1:] == (0.0, 1.0)
  with pytest.raises(ValueError, match="5 successes in 3"):
    intervals.wilson(5, 3)


def test_bootstrap_constant_and_reproducible():
  assert intervals.bootstrap_mean([3, 3, 3, 3]) == (3.0, 3.0, 3.0)
  x = np.random.default_rng(0).integers(0, 7, 45)
  assert intervals.bootstrap_mean(x, seed=1) == intervals.bootstrap_mean(x, seed=1)
  assert all(np.isnan(intervals.bootstrap_mean([])))


def test_bootstrap_normal_theory():
  """For a large sample the percentile interval is close to mean +- 1.96 s / sqrt(n)."""
  x = np.random.default_rng(0).normal(2.0, 1.5, 2000)
  mean, lo, hi = intervals.bootstrap_mean(x, resamples=4000)
  half = 1.959964 * x.std() / np.sqrt(x.size)
  assert mean == pytest.approx(x.mean())
  assert lo == pytest.approx(mean - half, abs=0.1 * half)
  assert hi == pytest.approx(mean + half, abs=0.1 * half)


def test_bootstrap_matches_scipy_percentile():
  stats = pytest.importorskip("scipy.stats")
  x = np.random.default_rng(3).choice([0, 1, 2, 4, 6], 45, p=[0.3, 0.1, 0.2, 0.2, 0.2])
  ci = stats.bootstrap((x,), np.mean, method="percentile", n_resamples=20000,
                       random_state=np.random.default_rng(0)).confidence_interval
  _, lo, hi = intervals.bootstrap_mean(x, resamples=20000)
  assert lo == pytest.approx(ci.low, abs=0.06)
  assert hi == pytest.approx(ci.high, abs=0.06)
