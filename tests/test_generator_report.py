"""experiments/generator_control_report.py on the pointmass probe at a tiny budget: the two
arms come from one vmapped run, the oscillation is the std over the last 20% of the curve,
and bad input stops before anything runs. CPU, about 20 s (compilation-bound)."""

import csv
import json

import numpy as np
import pytest

from cgail_jax.host import cli
from paper import generator_report as gr


def tiny(tmp, **overrides):
  # one PPO iteration (320 env steps) a chunk: the tests read the bookkeeping, not learning
  return gr.Args(**{**dict(env="pointmass", alpha="0,-0.1", seeds=2, total_steps=1_600,
                           num_envs=16, chunks=5, eval_episodes=4, density_steps=100,
                           results=tmp / "results", runs_dir=tmp / "runs"), **overrides})


@pytest.fixture(scope="module")
def written(tmp_path_factory):
  tmp = tmp_path_factory.mktemp("gc")
  args = tiny(tmp, seed=3)  # seeds 3 and 4: --seed offsets them, to add seeds to a report
  md = gr.compare(args, "test")
  return args, md, json.loads((args.results / "pointmass.json").read_text())


def test_both_arms_every_seed_from_one_run(written):
  args, md, data = written
  assert sorted((r["alpha"], r["seed"]) for r in data["runs"]) == [
      (-0.1, 3), (-0.1, 4), (0.0, 3), (0.0, 4)]
  assert all(r["k"] == 1.0 for r in data["runs"])
  run_eval = json.loads((args.runs_dir / "pointmass" / "eval.json").read_text())
  finals = {(r["alpha"], r["seed"]): r["normalized_score"] for r in run_eval["runs"]}
  assert {(r["alpha"], r["seed"]): r["final"] for r in data["runs"]} == finals
  text = md.read_text()
  assert "| 0 | D only (controlled GAIL) |" in text and "| -0.1 | D and generator |" in text


def test_oscillation_is_the_std_over_the_last_fifth(written):
  args, _, data = written
  with open(args.runs_dir / "pointmass" / "metrics.csv", newline="") as f:
    table = list(csv.DictReader(f))
  assert len(table) == 5
  for r in data["runs"]:
    label = f"k=1,alpha={r['alpha']:g},seed={r['seed']}"
    curve = [float(row[f"eval/normalized_score[{label}]"]) for row in table]
    # 5 evaluations: the last 20% of training holds the last two (steps 1280 and 1600)
    assert r["evaluations_in_last_20pct"] == 2
    assert r["oscillation"] == pytest.approx(float(np.std(curve[-2:])), abs=1e-12)


def test_oscillation_function():
  steps = np.arange(1, 11) * 100.0
  scores = np.array([0, 0, 0, 0, 0, 0, 0, 1.0, 0.0, 1.0])
  assert gr.oscillation(steps, scores) == pytest.approx(np.std([1.0, 0.0, 1.0]))


@pytest.mark.parametrize("overrides, message", [
    (dict(alpha="-0.1"), "needs 0 (the discriminator-only arm)"),
    (dict(alpha="0"), "needs 0 (the discriminator-only arm)"),
    (dict(env="nope"), "unknown task 'nope'"),
])
def test_bad_input_is_one_line(capsys, tmp_path, overrides, message):
  assert cli.guarded(lambda: gr.compare(tiny(tmp_path, **overrides))) == 2
  err = capsys.readouterr().err.strip().splitlines()
  assert len(err) == 1 and message in err[0]
  assert not (tmp_path / "results").exists() and not (tmp_path / "runs").exists()


def test_existing_results_are_kept(capsys, written):
  args, md, _ = written
  before = md.read_text()
  assert cli.guarded(lambda: gr.compare(args)) == 2
  assert "results exist" in capsys.readouterr().err
  assert md.read_text() == before
