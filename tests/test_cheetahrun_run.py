"""results/playground_cheetahrun/ holds what its README says: the command (``run.py
--env playground:CheetahRun --k 0,10 --seeds 5``, no recipe flag) at the from-scratch recipe
of its kin among the built-in tasks, HalfCheetah, with the staggered first episodes that
Playground's tasks add; the control is that command with ``--staggered-starts False``, the
variant GAIL at twice the steps; every chunk finished. Checked without the Playground extra:
the recorded recipes against HalfCheetah's as built today."""

import json

import pytest

from cgail_jax.host import records
from cgail_jax.host.config import RunConfig
from cgail_jax.host.settings import resolve

from conftest import ROOT
from test_scratch_runs import LEFT_TO_THE_RECIPE

FOLDER = ROOT / "results" / "playground_cheetahrun"
RUN = FOLDER / "playground__CheetahRun"
CONTROL, VARIANT = FOLDER / "staggered_off", FOLDER / "variants" / "steps_12m"
BEFORE = FOLDER / "staggered_off_h100" / "playground__CheetahRun"  # session 15's, on an H100


def config(run):
  return json.loads((run / "config.json").read_text())


def final_runs(run):
  return json.loads((run / "eval.json").read_text())["runs"]


def test_the_run_is_the_command_the_readme_names():
  args = config(RUN)["args"]
  assert (args["env"], args["algo"], args["k"], args["seeds"], args["seed"]) == (
      "playground:CheetahRun", "cgail", "0,10", 5, 0)
  assert args.get("recipe", "scratch") == "scratch" and args["preset"] == "default"
  assert args["alpha"] == "0" and args["init_from_bc"] == 0
  for flag in LEFT_TO_THE_RECIPE:
    assert args.get(flag) is None, flag


def test_the_control_and_the_variant_change_one_flag_each():
  run = config(RUN)
  control, variant = config(CONTROL)["args"], config(VARIANT)["args"]
  differ = lambda other: {k for k, v in other.items() if run["args"].get(k) != v}
  assert differ(control) == {"staggered_starts", "out", "max_seconds"}
  assert differ(variant) == {"k", "total_steps", "out"}
  assert variant["k"] == "0" and variant["total_steps"] == 2 * run["recipe"]["total_steps"]


@pytest.mark.parametrize("run, staggered", [(RUN, True), (VARIANT, True), (CONTROL, False),
                                            (BEFORE, False)])
def test_its_recipe_is_halfcheetahs_from_scratch_recipe_with_or_without_staggering(
    run, staggered):
  recorded = records.migrate(config(run))["recipe"]
  # the migration reads settings added since a run ran as it ran them
  # (records.ADDED_SETTINGS); fixed_horizon and normalize_reward are what the task makes of
  # the recipe (CheetahRun never terminates), not the recipe's settings
  changes = records.recipe_changes(
      resolve(RunConfig(env="halfcheetah", staggered_starts=staggered)), recorded)
  assert [c for c in changes if not c.startswith(("fixed_horizon:", "normalize_reward:"))] == []


@pytest.mark.parametrize("run", [RUN, VARIANT, CONTROL, BEFORE])
def test_every_chunk_finished(run):
  done = json.loads((run / "eval.json").read_text())
  assert done["chunks_done"] == done["chunks"] == config(run)["args"]["chunks"]


def test_gail_clears_the_bar_staggered_and_not_without():
  def gail(run):  # the seed mean at k = 0
    scores = [r["normalized_score"] for r in final_runs(run) if r["k"] == 0]
    assert len(scores) == config(run)["args"]["seeds"]
    return sum(scores) / len(scores)
  assert gail(RUN) >= 0.85 > gail(CONTROL)


def test_the_stalled_seeds_final_returns_the_readme_states():
  final = {(r["k"], r["seed"]): r for r in final_runs(BEFORE)}
  quoted = [final[(0.0, s)] for s in (0, 3)]
  assert all(r["normalized_score"] < 0.05 for r in quoted)  # stalled
  assert ["{:.1f} ± {:.1f}".format(r["return_mean"], r["return_std"]) for r in quoted] == [
      "0.5 ± 0.1", "2.4 ± 0.4"]


def test_the_shipped_experts_evaluation_the_readme_states():
  expert = json.loads((ROOT / "data" / "experts" / "playground__CheetahRun" / "expert.json")
                      .read_text())
  assert "{:.1f} ± {:.1f} over {} episodes".format(
      expert["eval_return_mean"], expert["eval_return_std"], expert["eval_episodes"]) == (
      "886.4 ± 7.1 over 128 episodes")
