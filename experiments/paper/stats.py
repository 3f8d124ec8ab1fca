"""Statistics of one (task, method) cell of Table 1, over its S seeds.

  * raw: mean and std (ddof=0, as demos computes the reference stds) of the S per-seed final
    returns, so a method's std is across seeds while Random's and Expert's are across episodes;
  * normalised score per seed, ``scores.normalized_score`` (0 = random, 1 = expert mean);
  * IQM: rliable's ``aggregate_iqm``, ``scipy.stats.trim_mean(x, 0.25)`` over all scores,
    which cuts ``int(0.25 * S)`` from each end: 1 of 5 (the mean of the middle 3), 0 of 3;
  * a 95% percentile-bootstrap CI of the IQM, seeds resampled within each task (stratified,
    rliable's ``task_bootstrap=False``), 10000 draws from a fixed seed. Own code rather than
    ``rliable.library.get_interval_estimates``: that module imports ``arch``, which fails to
    import against pandas 3 here, and one code path keeps the CI independent of that;
  * oscillation (the paper's "smaller range of oscillations", issue 8's measure): per seed,
    the population std of the normalised curve over its evaluations in the last
    ``LAST_FRACTION`` of training (env steps >= 0.8 x its last evaluation's), then the
    mean over seeds.
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Sequence

import numpy as np

from paper.results_tree import Curves, Reference, normalize

try:  # only numpy and scipy underneath; rliable.library is the part that needs arch
  from rliable import metrics as _rliable_metrics
except ImportError:  # pragma: no cover - rliable is a dependency
  _rliable_metrics = None

THRESHOLD = 0.9
LAST_FRACTION = 0.2
BOOTSTRAP_REPS = 10_000
BOOTSTRAP_SEED = 0
CI_SIZE = 0.95


class MeanCurve(NamedTuple):
  """A method's normalised curve over the env_steps every seed evaluated at; each is [T]."""
  env_steps: np.ndarray  # int64
  wall_s: np.ndarray     # float64, seed mean
  mean: np.ndarray       # float64, seed mean of the normalised return
  low: np.ndarray        # float64, seed min
  high: np.ndarray       # float64, seed max


class Crossing(NamedTuple):
  """The first evaluation from which a curve stays above the threshold to the end."""
  env_steps: int | None  # None: never
  wall_s: float | None


def iqm(x, axis: int = -1) -> np.ndarray:
  """25% trimmed mean along ``axis``, as ``scipy.stats.trim_mean(x, 0.25)``: drops the
  ``int(0.25 n)`` smallest and largest values. float [..., n] -> float [...]."""
  x = np.sort(np.asarray(x, np.float64), axis=axis)
  n = x.shape[axis]
  cut = int(0.25 * n)
  return np.take(x, np.arange(cut, n - cut), axis=axis).mean(axis=axis)


def point_iqm(x) -> float:
  """IQM of all of ``x``: rliable's ``aggregate_iqm`` when it imports, else ``iqm``."""
  flat = np.asarray(x, np.float64).ravel()
  return float(_rliable_metrics.aggregate_iqm(flat) if _rliable_metrics else iqm(flat))


def bootstrap_ci(strata: Sequence[np.ndarray], statistic: Callable = iqm,
                 reps: int = BOOTSTRAP_REPS, size: float = CI_SIZE,
                 seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
  """Percentile CI of ``statistic`` over the concatenated strata (one per task, float [S_t]),
  each resampled with replacement within itself. ``statistic`` maps [reps, n] -> [reps]."""
  rng = np.random.default_rng(seed)
  draws = [x[rng.integers(0, len(x), (reps, len(x)))] for x in map(np.asarray, strata)]
  stats = statistic(np.concatenate(draws, axis=1), axis=-1)
  lo, hi = np.percentile(stats, [50 * (1 - size), 50 * (1 + size)])
  return float(lo), float(hi)


def mean_curve(curves: Curves, ref: Reference, where: str = "curves") -> MeanCurve:
  """Seed mean, min and max of the normalised curves at the env_steps all seeds share, so a
  seed that stopped early does not change the mean's population part-way."""
  seeds = np.unique(curves.seed)
  common = sorted(set.intersection(*(set(curves.env_steps[curves.seed == s].tolist())
                                     for s in seeds)))
  if not common:
    raise ValueError(f"{where}: the seeds share no evaluation env_steps")
  keep = np.isin(curves.env_steps, common)
  norm, wall = [], []
  for s in seeds:
    rows = np.flatnonzero(keep & (curves.seed == s))
    rows = rows[np.argsort(curves.env_steps[rows])]
    norm.append(normalize(ref, curves.returns[rows]))
    wall.append(curves.wall_s[rows])
  norm = np.stack(norm)  # [S, T]
  return MeanCurve(np.array(common, np.int64), np.stack(wall).mean(0), norm.mean(0),
                   norm.min(0), norm.max(0))


def last_part(steps: np.ndarray) -> np.ndarray:
  """Mask of the evaluations in the last ``LAST_FRACTION`` of training."""
  return steps >= (1.0 - LAST_FRACTION) * steps.max()


def oscillation(steps: np.ndarray, scores: np.ndarray) -> float:
  """Population std of ``scores`` over ``last_part(steps)``."""
  return float(scores[last_part(steps)].std())


def seed_curves(curves: Curves, ref: Reference):
  """Each seed's (env_steps, wall_s, normalised score), all [T] in env-step order."""
  for s in np.unique(curves.seed):
    rows = np.flatnonzero(curves.seed == s)
    rows = rows[np.argsort(curves.env_steps[rows])]
    yield curves.env_steps[rows], curves.wall_s[rows], normalize(ref, curves.returns[rows])


def seed_oscillations(curves: Curves, ref: Reference) -> np.ndarray:
  """``oscillation`` of each seed's normalised curve, float64 [S] in seed order."""
  return np.asarray([oscillation(steps, norm) for steps, _, norm in seed_curves(curves, ref)])


def first_sustained_crossing(env_steps: np.ndarray, wall_s: np.ndarray, values: np.ndarray,
                             threshold: float = THRESHOLD) -> Crossing:
  """The first evaluation i with values[j] > threshold for every j >= i; all [T]."""
  below = np.flatnonzero(~(np.asarray(values) > threshold))
  if below.size and below[-1] == len(values) - 1:
    return Crossing(None, None)
  i = below[-1] + 1 if below.size else 0
  return Crossing(int(env_steps[i]), float(wall_s[i]))


def seed_reaching(curves: Curves, ref: Reference, threshold: float = THRESHOLD) -> np.ndarray:
  """Per seed, the env steps from which its own normalised curve stays above ``threshold``
  (``first_sustained_crossing``), NaN where it does not; float64 [S] in seed order."""
  out = []
  for steps, wall, norm in seed_curves(curves, ref):
    c = first_sustained_crossing(steps, wall, norm, threshold)
    out.append(np.nan if c.env_steps is None else float(c.env_steps))
  return np.asarray(out)


def seed_oscillations_after_reaching(curves: Curves, ref: Reference,
                                     threshold: float = THRESHOLD) -> np.ndarray:
  """Per seed, the population std of its normalised curve over the evaluations from the
  first one above ``threshold`` to its last (the oscillation around the expert once it has
  been reached), NaN where no evaluation passes it; float64 [S] in seed order."""
  out = []
  for _, _, norm in seed_curves(curves, ref):
    above = np.flatnonzero(norm > threshold)
    out.append(float(norm[above[0]:].std()) if above.size else np.nan)
  return np.asarray(out)


def difference_ci(a: np.ndarray, b: np.ndarray, reps: int = BOOTSTRAP_REPS,
                  size: float = CI_SIZE, seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
  """Percentile CI of mean(a) - mean(b), each resampled with replacement within itself."""
  rng = np.random.default_rng(seed)
  a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
  draws = (a[rng.integers(0, len(a), (reps, len(a)))].mean(1)
           - b[rng.integers(0, len(b), (reps, len(b)))].mean(1))
  lo, hi = np.percentile(draws, [50 * (1 - size), 50 * (1 + size)])
  return float(lo), float(hi)
