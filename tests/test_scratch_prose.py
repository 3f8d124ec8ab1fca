"""The numbers results/from_scratch/README.md's prose (and docs/history.md's) states about
HalfCheetah's and Walker2d's from-scratch runs, recomputed from their metrics.csv: a run
replaced, or a number mistyped in this file, fails here. The prose itself is not read (the
tables beside it are generated and checked by test_doc_tables.py); a number edited there
is to be edited here too."""

import csv

import numpy as np

from conftest import ROOT

SCRATCH = ROOT / "results" / "from_scratch"
SEEDS = range(5)


def columns(task: str, name: str, k: str) -> np.ndarray:
  """float [chunks, seeds] of metrics.csv's ``name[k=K,seed=S]``."""
  with open(SCRATCH / task / "metrics.csv", newline="") as f:
    rows = list(csv.DictReader(f))
  return np.array([[float(r[f"{name}[k={k},seed={s}]"]) for s in SEEDS] for r in rows])


def score(task: str, k: str) -> np.ndarray:
  return columns(task, "eval/normalized_score", k)


def d_pair(task: str, k: str, chunk: int) -> str:
  """'E / P': the seed means of D on the expert's and the policy's batch after ``chunk``."""
  e, p = (columns(task, f"disc/{b}_D", k)[chunk].mean() for b in ("expert", "policy"))
  return f"{e:.2f} / {p:.2f}"


def test_halfcheetahs_discriminator_and_k10s_lag():
  # GAIL's D after the first and the fifth chunk
  assert (d_pair("halfcheetah", "0", 0), d_pair("halfcheetah", "0", 4)) == (
      "0.55 / 0.40", "0.52 / 0.49")
  # k = 10 behind GAIL on three seeds or more at every chunk from 0.6M steps on but one
  behind = (score("halfcheetah", "10") < score("halfcheetah", "0")).sum(axis=1)[1:]
  assert (behind >= 3).sum() == len(behind) - 1


def test_walker2ds_early_lead_and_late_lag():
  lead = score("walker2d", "10") - score("walker2d", "0")
  ahead = (lead > 0).sum(axis=1)
  # ahead on four or five seeds at 11 of the first 12 chunks, three seeds at the tenth (5.7M)
  assert (ahead[:12] >= 4).sum() == 11 and ahead[9] == 3
  # by 0.10 at 0.57M and by 0.23-0.35 between 2.3M and 4.6M (chunks 4-8)
  mean = lead.mean(axis=1)
  assert [f"{x:.2f}" for x in (mean[0], mean[3:8].min(), mean[3:8].max())] == [
      "0.10", "0.23", "0.35"]
  # k = 1 ahead of GAIL by 0.11-0.17 from 5.7M to 6.9M (chunks 10-12)
  k1 = (score("walker2d", "1") - score("walker2d", "0")).mean(axis=1)[9:12]
  assert (f"{k1.min():.2f}", f"{k1.max():.2f}") == ("0.11", "0.17")
  assert (ahead[13:] <= 2).all()  # k = 10 behind on most seeds from 8M on
  # D after the first chunk: k = 10 against GAIL
  assert (d_pair("walker2d", "10", 0), d_pair("walker2d", "0", 0)) == (
      "0.64 / 0.35", "0.93 / 0.05")


def test_the_cut_walker2d_run_against_the_finished_one_at_11_5m():
  with open(ROOT / "benchmarks" / "results" / "recipe_job_o-h200"
            / "run_walker2d" / "metrics.csv", newline="") as f:
    row = next(r for r in csv.DictReader(f) if float(r["env_steps"]) == 11_468_800)
  cut = [np.mean([float(row[f"eval/normalized_score[k={k},seed={s}]"]) for s in SEEDS])
         for k in ("0", "10")]
  done = [score("walker2d", k)[-1].mean() for k in ("0", "10")]
  assert [f"{x:.3f}" for x in cut + done] == ["0.935", "0.906", "0.904", "0.807"]
