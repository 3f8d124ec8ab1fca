"""Table 1's statistics on their own (experiments/paper/stats.py, through report's names):
IQM against scipy, bootstrap CIs' invariants, the sustained crossing, the seed-mean curve
and the per-seed measures, each against a hand-worked value. CPU only, no training."""

import numpy as np
import pytest
import scipy.stats

from paper import report


def test_seed_oscillations_split_by_seed_in_any_row_order():
  ref = report.Reference(0.0, 1.0, 1.0, 1.0)
  curves = report.Curves(seed=np.array([1, 1, 1, 0, 0, 0]),
                         env_steps=np.array([10, 0, 5, 0, 10, 9]),
                         wall_s=np.zeros(6), returns=np.array([1.0, 7.0, 0.5, 3.0, 0.2, 0.6]))
  # seed 0: steps >= 8 are 9 and 10 -> std(0.6, 0.2); seed 1: only 10 -> 0
  np.testing.assert_allclose(report.seed_oscillations(curves, ref), [0.2, 0.0], atol=1e-12)


def test_iqm_matches_scipy_trim_mean():
  rng = np.random.default_rng(0)
  for n in (1, 3, 4, 5, 8, 10, 11):
    x = rng.normal(size=(7, n))
    np.testing.assert_allclose(report.iqm(x), scipy.stats.trim_mean(x, 0.25, axis=1),
                               rtol=1e-12)
  assert report.iqm([1.0, 2.0, 3.0, 4.0, 100.0]) == 3.0  # the outlier is cut


def test_bootstrap_ci_invariants():
  rng = np.random.default_rng(1)
  x = rng.normal(3.0, 2.0, size=400)
  lo, hi = report.bootstrap_ci([x], statistic=lambda a, axis: a.mean(axis=axis))
  half = 1.96 * x.std() / np.sqrt(len(x))  # the normal approximation of the mean's CI
  assert (lo, hi) == pytest.approx((x.mean() - half, x.mean() + half), abs=0.05 * half)
  # Stratified: each draw keeps five of each task, so the pooled mean of 0s and 1s is 0.5.
  strata = [np.zeros(5), np.ones(5)]
  assert report.bootstrap_ci(strata, statistic=lambda a, axis: a.mean(axis=axis)) == (0.5, 0.5)
  assert report.bootstrap_ci([x]) == report.bootstrap_ci([x])  # fixed seed


@pytest.mark.parametrize("values, expected", [
    ([0.95, 0.99, 1.0], 0),        # above throughout: the first evaluation
    ([0.5, 0.95, 0.8, 0.91], 3),   # the last crossing counts
    ([0.5, 0.95, 0.9], None),      # exactly 0.9 is not above
    ([0.95, 0.95, 0.5], None),
])
def test_first_sustained_crossing(values, expected):
  steps = np.arange(len(values)) * 10
  c = report.first_sustained_crossing(steps, steps / 10.0, np.array(values))
  assert c.env_steps == (None if expected is None else steps[expected])


def test_mean_curve_uses_steps_all_seeds_share():
  ref = report.Reference(0.0, 1.0, 10.0, 1.0)
  curves = report.Curves(seed=np.array([0, 0, 0, 1, 1]), env_steps=np.array([0, 5, 10, 5, 0]),
                         wall_s=np.array([0.0, 1.0, 2.0, 3.0, 2.0]),
                         returns=np.array([0.0, 4.0, 10.0, 6.0, 2.0]))
  c = report.mean_curve(curves, ref)
  np.testing.assert_array_equal(c.env_steps, [0, 5])  # seed 1 stopped before 10
  np.testing.assert_allclose(c.mean, [0.1, 0.5])
  np.testing.assert_allclose(c.low, [0.0, 0.4])
  np.testing.assert_allclose(c.high, [0.2, 0.6])
  np.testing.assert_allclose(c.wall_s, [1.0, 2.0])


def test_seed_reaching_and_oscillation_after_reaching_by_hand():
  ref = report.Reference(0.0, 1.0, 1.0, 1.0)
  curves = report.Curves(seed=np.array([0, 0, 0, 1, 1, 1]),
                         env_steps=np.array([20, 0, 10, 0, 10, 20]),
                         wall_s=np.zeros(6), returns=np.array([0.95, 0.1, 0.92, 0.1, 0.95, 0.5]))
  # seed 0 (rows out of order): above 0.9 from 10 on; seed 1 passes at 10 but falls back
  np.testing.assert_array_equal(report.seed_reaching(curves, ref), [10.0, np.nan])
  np.testing.assert_allclose(report.seed_oscillations_after_reaching(curves, ref),
                             [np.std([0.92, 0.95]), np.std([0.95, 0.5])], atol=1e-12)
  never = curves._replace(returns=np.full(6, 0.5))
  assert np.isnan(report.seed_oscillations_after_reaching(never, ref)).all()


def test_difference_ci_of_constant_seeds_is_the_difference_itself():
  assert report.difference_ci(np.full(5, 0.9), np.full(3, 0.4)) == pytest.approx((0.5, 0.5))
  rng = np.random.default_rng(2)
  a, b = rng.normal(1.0, 1.0, 400), rng.normal(0.0, 1.0, 400)
  lo, hi = report.difference_ci(a, b)
  half = 1.96 * np.sqrt(a.var() / 400 + b.var() / 400)  # the normal approximation
  assert (lo, hi) == pytest.approx((a.mean() - b.mean() - half, a.mean() - b.mean() + half),
                                   abs=0.06 * half)
