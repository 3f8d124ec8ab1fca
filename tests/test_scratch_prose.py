"""The numbers results/from_scratch/README.md's prose quotes about HalfCheetah's and Walker2d's
runs, recomputed from their metrics.csv: a run replaced, or a number mistyped, fails here
(the tables beside the prose are generated and checked by test_doc_tables.py)."""

import csv

import numpy as np

from conftest import ROOT

SCRATCH = ROOT / "results" / "from_scratch"
PROSE = (SCRATCH / "README.md").read_text()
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


def in_prose(text: str) -> None:
  assert text in " ".join(PROSE.split()), text


def test_halfcheetahs_discriminator_and_k10s_lag():
  in_prose(f"GAIL's D is {d_pair('halfcheetah', '0', 0)} on the expert's / the policy's "
           f"batch after the first chunk, {d_pair('halfcheetah', '0', 4)} after the fifth")
  behind = (score("halfcheetah", "10") < score("halfcheetah", "0")).sum(axis=1)[1:]
  assert (behind >= 3).sum() == len(behind) - 1  # "at every chunk from 0.6M steps on but one"
  in_prose("behind GAIL on three seeds or more at every chunk from 0.6M steps on but one")


def test_walker2ds_early_lead_and_late_lag():
  lead = score("walker2d", "10") - score("walker2d", "0")
  ahead = (lead > 0).sum(axis=1)
  assert (ahead[:12] >= 4).sum() == 11 and ahead[9] == 3
  in_prose("ahead of GAIL on four or five seeds at 11 of the first 12 chunks (to 6.9M "
           "steps; three seeds at 5.7M)")
  mean = lead.mean(axis=1)
  in_prose(f"by {mean[0]:.2f} at 0.57M and by {mean[3:8].min():.2f}-{mean[3:8].max():.2f} "
           "between 2.3M and 4.6M")
  k1 = (score("walker2d", "1") - score("walker2d", "0")).mean(axis=1)[9:12]
  in_prose(f"k = 1 by {k1.min():.2f}-{k1.max():.2f} from 5.7M to 6.9M")
  assert (ahead[13:] <= 2).all()  # "k = 10 falls behind on most seeds from 8M on"
  in_prose("k = 10 falls behind on most seeds from 8M on")
  in_prose(f"after the first chunk k = 10's D is {d_pair('walker2d', '10', 0)}, GAIL's "
           f"{d_pair('walker2d', '0', 0)}")



def test_the_cut_walker2d_run_as_recipes_log_quotes_it():
  with open(ROOT / "benchmarks" / "results" / "recipe_job_o-h200"
            / "run_walker2d" / "metrics.csv", newline="") as f:
    row = next(r for r in csv.DictReader(f) if float(r["env_steps"]) == 11_468_800)
  mean = {k: np.mean([float(row[f"eval/normalized_score[k={k},seed={s}]"]) for s in SEEDS])
          for k in ("0", "10")}
  log = " ".join((ROOT / "docs" / "recipes-log.md").read_text().split())
  assert (f"at 11.5M the cut run had GAIL at {mean['0']:.3f} and k = 10 at "
          f"{mean['10']:.3f}, this one {score('walker2d', '0')[-1].mean():.3f} and "
          f"{score('walker2d', '10')[-1].mean():.3f}") in log
