"""The claims table of one run.py program (C-GAIL against GAIL on the same seeds), on a
hand-made run directory: paired differences, sustained crossings and oscillations against
hand-worked values. CPU only, no training."""

import csv
import json

import numpy as np
import pytest

from paper import run_claims

STEPS = [1000, 2000, 3000, 4000]
WALL = [10.0, 20.0, 30.0, 40.0]
# normalised curves per (k, seed); the last value is also eval.json's final score
CURVES = {
    (0.0, 0): [0.2, 0.95, 0.85, 0.92],   # stays above 0.9 from 4000 (40 s)
    (0.0, 1): [0.5, 0.91, 0.93, 0.97],   # from 2000 (20 s)
    (0.0, 2): [0.1, 0.2, 0.3, 0.4],      # never passes it
    (10.0, 0): [0.3, 0.96, 0.97, 0.99],  # from 2000
    (10.0, 1): [0.95, 0.96, 0.97, 0.98],  # from 1000 (10 s)
    (10.0, 2): [0.1, 0.2, 0.95, 0.5],    # passes it at 3000, falls back: never stays
}


def write_run(path, curves=CURVES):
  path.mkdir()
  names = {key: f"eval/normalized_score[k={key[0]:g},seed={key[1]}]" for key in curves}
  with (path / "metrics.csv").open("w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["env_steps", "disc/bce", *names.values(), "time/wall_s"])
    for i, (s, t) in enumerate(zip(STEPS, WALL)):
      w.writerow([s, 0.5, *(c[i] for c in curves.values()), t])
  runs = [{"k": k, "seed": seed, "normalized_score": c[-1]} for (k, seed), c in curves.items()]
  (path / "eval.json").write_text(json.dumps({"runs": runs}))
  return path


def test_program_loads_per_k_in_seed_order(tmp_path):
  program = run_claims.load_program(write_run(tmp_path / "run"))
  assert list(program) == [0.0, 10.0]
  np.testing.assert_array_equal(program[10.0].seeds, [0, 1, 2])
  np.testing.assert_allclose(program[10.0].norm[2], CURVES[(10.0, 2)])
  np.testing.assert_allclose(program[0.0].final, [0.92, 0.97, 0.4])


def test_paired_ci_resamples_seeds_together():
  a = np.array([0.5, 0.9, 0.2, 0.7])
  # b = a - 0.1 exactly: every resample of the pairs differs by 0.1, a CI of width 0
  lo, hi = run_claims.paired_difference_ci(a, a - 0.1)
  assert lo == pytest.approx(0.1) and hi == pytest.approx(0.1)
  # resampled apart (the unpaired way) the same numbers would spread widely
  lo, hi = run_claims.paired_difference_ci(a, a[::-1])
  assert lo < 0 < hi


def test_reaching_and_oscillation_by_hand(tmp_path):
  program = run_claims.load_program(write_run(tmp_path / "run"))
  r = run_claims.reaching(program[0.0])
  np.testing.assert_allclose(r.env_steps, [4000, 2000, np.nan])
  np.testing.assert_allclose(r.wall_s, [40, 20, np.nan])
  np.testing.assert_allclose(r.oscillation, [np.std([0.95, 0.85, 0.92]),
                                             np.std([0.91, 0.93, 0.97]), np.nan])
  r = run_claims.reaching(program[10.0])
  np.testing.assert_allclose(r.env_steps, [2000, 1000, np.nan])
  assert r.oscillation[2] == pytest.approx(np.std([0.95, 0.5]))


def test_claims_table_rows(tmp_path):
  table = run_claims.claims_table(run_claims.load_program(write_run(tmp_path / "run")))
  lines = table.splitlines()
  assert len(lines) == 4 and lines[2].startswith("| 0 (GAIL) | 0.763 (0.400, 0.970) | — |")
  gail = lines[2].split(" | ")
  assert gail[3] == "3,000 (2/3)" and gail[4] == "30 (2/3)"
  k10 = lines[3].split(" | ")
  diff = np.mean([0.99 - 0.92, 0.98 - 0.97, 0.5 - 0.4])
  assert k10[2].startswith(f"{diff:+.3f} [")
  assert k10[3] == "1,500 (2/3)" and k10[4] == "15 (2/3)"


def test_a_program_without_gail_or_with_other_seeds_is_refused(tmp_path):
  only_k10 = {key: c for key, c in CURVES.items() if key[0] == 10.0}
  with pytest.raises(ValueError, match="no GAIL"):
    run_claims.claims_table(run_claims.load_program(write_run(tmp_path / "a", only_k10)))
  other = {key: c for key, c in CURVES.items() if key != (10.0, 2)}
  with pytest.raises(ValueError, match="ran seeds"):
    run_claims.claims_table(run_claims.load_program(write_run(tmp_path / "b", other)))
  with pytest.raises(ValueError, match="metrics.csv"):
    run_claims.load_program(tmp_path / "missing")
