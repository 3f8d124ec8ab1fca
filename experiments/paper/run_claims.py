"""The paper's claims from one run.py program that trained GAIL (k = 0) and C-GAIL (k > 0)
on the same seeds: C-GAIL against GAIL seed by seed.

Read from a run directory as ``experiments/run.py`` writes it: ``eval.json`` (each run's
final normalised score), ``metrics.csv`` (``eval/normalized_score[k=K,seed=S]`` and
``time/wall_s`` after every chunk) and ``config.json``. Per k:

  * final normalised score: seed mean, lowest and highest seed;
  * C-GAIL minus GAIL on the same seeds, with a 95% paired percentile-bootstrap CI (the
    seeds resampled together, ``paired_difference_ci``);
  * env steps and program seconds from which a seed's curve stays above 0.9 to the end
    (``stats.first_sustained_crossing``), seed mean over the seeds that do, and how many;
  * oscillation after reaching it: the std of a seed's curve from its first evaluation above
    0.9 to its last (``stats.seed_oscillations_after_reaching``' measure), seed mean.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from paper import run_files
from paper.stats import (BOOTSTRAP_REPS, BOOTSTRAP_SEED, CI_SIZE, THRESHOLD,
                         first_sustained_crossing)


class KCurves(NamedTuple):
  """One k's runs of a program: every array is over the same seeds and evaluations."""
  k: float
  seeds: np.ndarray      # int64 [S]
  env_steps: np.ndarray  # int64 [T]
  wall_s: np.ndarray     # float64 [T], the program's clock after each chunk
  norm: np.ndarray       # float64 [S, T], normalised score after each chunk
  final: np.ndarray      # float64 [S], eval.json's final normalised score


def load_program(run_dir: Path) -> dict[float, KCurves]:
  """Every k of a run directory (``run_files.load_run_dir``'s groups; runs with a generator
  controller, whose labels carry alpha, are not C-GAIL against GAIL and are left out), in k
  order. Raises ValueError naming the file and what is missing from it."""
  run_dir = Path(run_dir)
  if not (run_dir / "metrics.csv").is_file():
    raise ValueError(f"{run_dir / 'metrics.csv'}: missing")
  source = run_files.load_run_dir(run_dir, run_dir.name, None, "final")
  wall = source.facts["clock"]
  out = {}
  for g in source.groups:
    fields = run_files.parse_label(g.key)
    if list(fields) != ["k"]:
      continue
    if len(wall) != len(g.steps):
      raise ValueError(f"{run_dir / 'metrics.csv'}: {run_files.CLOCK} on {len(wall)} rows, "
                       f"evaluations on {len(g.steps)}")
    out[float(fields["k"])] = KCurves(float(fields["k"]), g.seeds, g.steps, wall, g.curves,
                                      g.final)
  if not out:
    raise ValueError(f"{run_dir / 'metrics.csv'}: no {run_files.SCORE}[k=...,seed=...] runs")
  return dict(sorted(out.items()))


def paired_difference_ci(a, b, reps: int = BOOTSTRAP_REPS, size: float = CI_SIZE,
                         seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
  """Percentile CI of mean(a - b) over paired samples float [S], the pairs resampled with
  replacement (so a seed's shared luck cancels)."""
  d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
  rng = np.random.default_rng(seed)
  means = d[rng.integers(0, len(d), (reps, len(d)))].mean(1)
  lo, hi = np.percentile(means, [50 * (1 - size), 50 * (1 + size)])
  return float(lo), float(hi)


class Reaching(NamedTuple):
  env_steps: np.ndarray    # float64 [S], NaN where the seed never stays above
  wall_s: np.ndarray       # float64 [S], likewise
  oscillation: np.ndarray  # float64 [S], NaN where no evaluation passes the threshold


def reaching(c: KCurves, threshold: float = THRESHOLD) -> Reaching:
  """Per seed: where its curve starts to stay above ``threshold``, and its std from its first
  evaluation above it to its last."""
  steps, walls, osc = [], [], []
  for curve in c.norm:
    cross = first_sustained_crossing(c.env_steps, c.wall_s, curve, threshold)
    steps.append(np.nan if cross.env_steps is None else float(cross.env_steps))
    walls.append(np.nan if cross.wall_s is None else cross.wall_s)
    above = np.flatnonzero(curve > threshold)
    osc.append(float(curve[above[0]:].std()) if above.size else np.nan)
  return Reaching(np.asarray(steps), np.asarray(walls), np.asarray(osc))


def _mean_of_finite(x: np.ndarray, spec: str) -> str:
  finite = x[np.isfinite(x)]
  return f"{finite.mean():{spec}} ({len(finite)}/{len(x)})" if len(finite) else f"— (0/{len(x)})"


def claims_table(program: dict[float, KCurves], threshold: float = THRESHOLD) -> str:
  """Markdown: one row per k, GAIL (k = 0) first; raises ValueError without a k = 0 row or
  where a k's seeds differ from GAIL's."""
  if 0.0 not in program:
    raise ValueError("no GAIL (k = 0) runs to compare with")
  gail = program[0.0]
  header = ["k", "final: seed mean (lowest, highest)", "minus GAIL, same seeds [95% CI]",
            f"env steps to stay > {threshold:g} (seeds)", f"seconds to stay > {threshold:g}",
            "oscillation after reaching it (seeds)"]
  rows = []
  for k, c in program.items():
    if not np.array_equal(c.seeds, gail.seeds):
      raise ValueError(f"k = {k:g} ran seeds {c.seeds.tolist()}, GAIL {gail.seeds.tolist()}")
    if k == 0.0:
      diff = "—"
    else:
      lo, hi = paired_difference_ci(c.final, gail.final)
      diff = f"{(c.final - gail.final).mean():+.3f} [{lo:+.3f}, {hi:+.3f}]"
    r = reaching(c, threshold)
    rows.append([f"{k:g}" + (" (GAIL)" if k == 0.0 else ""),
                 f"{c.final.mean():.3f} ({c.final.min():.3f}, {c.final.max():.3f})", diff,
                 _mean_of_finite(r.env_steps, ",.0f"), _mean_of_finite(r.wall_s, ".0f"),
                 _mean_of_finite(r.oscillation, ".3f")])
  lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
  return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])
