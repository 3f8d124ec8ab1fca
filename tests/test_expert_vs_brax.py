"""benchmarks/expert_vs_brax.py: the mapping of a shipped expert's run onto brax's PPO (same
env steps per update, evaluations where the run's chunks ended), a tiny pointmass run of
every piece giving finite numbers, a saved table and brax's evaluator agreeing with ours on
its policy, and user errors as one ``error:`` line with exit 2 before anything compiles."""

import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest

import expert_vs_brax_table  # benchmarks/, on pytest's pythonpath

from cgail_jax.host import cli

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def script():
  spec = importlib.util.spec_from_file_location("expert_vs_brax",
                                                ROOT / "benchmarks" / "expert_vs_brax.py")
  module = importlib.util.module_from_spec(spec)
  sys.modules[spec.name] = module  # dataclasses look their module up while building Args
  spec.loader.exec_module(module)
  return module


@pytest.mark.parametrize("task, num_envs, chunks, selected_chunk", [
    ("hopper", 256, 8, 4), ("swimmer", 256, 8, 4), ("halfcheetah", 256, 11, 11),
    ("pointmass", 64, 5, 5)])
def test_brax_batches_and_evaluations_match_the_expert_run(script, task, num_envs, chunks,
                                                           selected_chunk):
  run = script.expert_run(task)
  settings = script.brax_settings(run)
  assert settings["num_envs"] == num_envs == run.config.num_envs
  assert script.steps_per_update(settings) == run.config.steps_per_iteration
  assert settings["num_updates_per_batch"] == run.config.num_epochs
  assert settings["discounting"] == pytest.approx(float(run.hparams.discount))
  assert settings["max_grad_norm"] is None  # the recipes' inf: brax's "no clipping"
  assert run.chunks == chunks and run.selected_steps == selected_chunk * run.chunk_steps
  assert run.total_steps == chunks * run.chunk_steps
  # brax's default evaluations fall exactly where the expert run's chunks ended
  steps = script.eval_steps(settings, run.total_steps, run.chunks)
  assert steps == [i * run.chunk_steps for i in range(chunks + 1)]
  assert run.selected_steps in steps


def test_swimmer_takes_the_discount_of_its_command_line(script):
  run = script.expert_run("swimmer")
  assert "--discount 0.9999" in run.info["command"]
  assert script.brax_settings(run)["discounting"] == pytest.approx(0.9999)


def test_a_tiny_pointmass_run_gives_finite_numbers_and_a_table(script, tmp_path, monkeypatch):
  monkeypatch.setattr(script.common, "RESULTS", tmp_path)
  args = script.Args(task="pointmass", total_steps=2560, evals=2, eval_episodes=4)
  assert cli.guarded(lambda: script.main(args)) == 0
  (md,) = tmp_path.glob("expert_vs_brax_pointmass-*.md")
  data = json.loads(md.with_suffix(".json").read_text())
  assert [p[0] for p in data["brax"]["curve"]] == [0, 1280, 2560]
  numbers = [v for p in data["brax"]["curve"] for v in p[1:]]
  numbers += [data["expert"][k] for k in ("mean", "std", "mean_length", "wall_s")]
  numbers += [data["brax"]["wall_s"], data["brax"]["train_s"], data["brax"]["eval_s"]]
  here = data["brax"]["last_policy_here"]
  numbers += [here["mean"], here["std"]]
  assert all(math.isfinite(v) for v in numbers), numbers
  assert data["brax_best"]["mean"] == max(p[1] for p in data["brax"]["curve"][1:])
  assert data["expert"]["episodes"] == here["episodes"] == 4
  # brax's evaluator and ours, on the same policy (other starts): the same measure
  last = data["brax_last"]["mean"]
  assert abs(here["mean"] - last) < 0.05 * abs(last), (here, last)
  # the probe's expert heads for the origin: near its optimum (1000 less the approach)
  assert data["expert"]["mean"] > 900 and data["expert"]["mean_length"] == 1000
  text = md.read_text()
  assert "shipped expert, re-evaluated here" in text
  # 2560 steps stop short of the expert's selected step count: no number stands for it
  assert data["brax_at_expert_steps"] is None is data["expert_minus_brax_at_expert_steps"]
  assert "| not reached |" in text and "short of the expert's selected" in text
  assert "(the nearest evaluation)" not in text
  assert data["command"].startswith("python ")


def test_brax_at_the_expert_steps_is_the_nearest_evaluation_only_once_reached(script):
  run = script.expert_run("pointmass")
  s, expert = run.selected_steps, {"mean": 900.0, "std": 1.0}
  point = lambda steps, mean: [steps, mean, 2.0, 1000.0]
  # evaluations straddle the selected steps: the nearer one stands for them, the later on a tie
  curve = [point(0, 1.0), point(s - 300, 50.0), point(s + 100, 60.0), point(2 * s, 40.0)]
  summary = script.summarize(run, curve, expert)
  assert summary["brax_at_expert_steps"]["steps"] == s + 100
  assert summary["expert_minus_brax_at_expert_steps"] == 840.0
  assert summary["brax_best"]["mean"] == 60.0 and summary["brax_last"]["steps"] == 2 * s
  tie = script.summarize(run, [point(0, 1.0), point(s - 5, 7.0), point(s + 5, 8.0)], expert)
  assert tie["brax_at_expert_steps"]["steps"] == s + 5
  assert "against brax at the expert's step count" in expert_vs_brax_table.difference_note(run, summary)
  # a run that stopped before them: its best is not brax at the expert's budget
  short = script.summarize(run, curve[:2], expert)
  assert short["brax_at_expert_steps"] is None
  assert short["expert_minus_brax_best"] == 850.0
  note = expert_vs_brax_table.difference_note(run, short)
  assert f"brax ran {s - 300:,} env steps, short of the expert's selected {s:,}" in note


@pytest.mark.parametrize("changes, message", [
    (dict(task="nope"), "error: unknown task 'nope'"),
    (dict(task="pointmass", expert_dir="MISSING"), "error: no expert for task 'pointmass'"),
    (dict(task="pointmass", expert_dir="OTHER"), "is for task 'hopper', not 'pointmass'"),
    (dict(task="pointmass", total_steps=0), "error: --total-steps must be >= 1, got 0"),
    (dict(task="pointmass", evals=-1), "error: --evals must be >= 1, got -1"),
    (dict(task="pointmass", eval_episodes=0), "error: --eval-episodes must be >= 1, got 0"),
])
def test_a_user_error_is_one_line_and_exit_2(script, tmp_path, monkeypatch, capsys, changes,
                                            message):
  monkeypatch.setattr(script.common, "RESULTS", tmp_path / "results")
  if changes.get("expert_dir") == "MISSING":
    changes["expert_dir"] = tmp_path / "none"
  elif changes.get("expert_dir") == "OTHER":
    changes["expert_dir"] = ROOT / "data" / "experts" / "hopper"
  args = script.Args(**changes)
  assert cli.guarded(lambda: script.main(args)) == 2
  out, err = capsys.readouterr()
  assert message in err and err.count("\n") == 1 and not out, (out, err)
  assert not (tmp_path / "results").exists()
