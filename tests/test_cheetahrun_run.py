"""results/playground_cheetahrun/ holds what its README says: issue 61's command (``run.py
--env playground:CheetahRun --k 0,10 --seeds 5``, no recipe flag) at the from-scratch
recipe of its kin among the built-in tasks, HalfCheetah, every chunk finished. Checked
without the Playground extra: the recorded recipe against HalfCheetah's as built today."""

import json

from cgail_jax.host import build
from cgail_jax.host.config import RunConfig

from conftest import ROOT
from test_scratch_runs import LEFT_TO_THE_RECIPE

RUN = ROOT / "results" / "playground_cheetahrun" / "playground__CheetahRun"


def test_the_run_is_the_issue_command():
  args = json.loads((RUN / "config.json").read_text())["args"]
  assert (args["env"], args["algo"], args["k"], args["seeds"], args["seed"]) == (
      "playground:CheetahRun", "cgail", "0,10", 5, 0)
  assert args.get("recipe", "scratch") == "scratch" and args["preset"] == "default"
  assert args["alpha"] == "0" and args["init_from_bc"] == 0
  for flag in LEFT_TO_THE_RECIPE:
    assert args.get(flag) is None, flag


def test_its_recipe_is_halfcheetahs_from_scratch_recipe():
  recorded = json.loads((RUN / "config.json").read_text())["recipe"]
  # recipe_changes reads settings added since it ran as it ran them (build.ADDED_SETTINGS);
  # fixed_horizon and normalize_reward are what the task makes of the recipe (CheetahRun
  # never terminates), not the recipe's settings
  changes = build.recipe_changes(RunConfig(env="halfcheetah"), recorded)
  assert [c for c in changes if not c.startswith(("fixed_horizon:", "normalize_reward:"))] == []


def test_every_chunk_finished():
  config = json.loads((RUN / "config.json").read_text())
  done = json.loads((RUN / "eval.json").read_text())
  assert done["chunks_done"] == done["chunks"] == config["args"]["chunks"]


def test_the_readme_quotes_the_stalled_seeds_final_returns_from_eval_json():
  runs = json.loads((RUN / "eval.json").read_text())["runs"]
  final = {(r["k"], r["seed"]): r for r in runs}
  text = " ".join((RUN.parent / "README.md").read_text().split())
  quoted = [final[(0.0, s)] for s in (0, 3)]
  assert all(r["normalized_score"] < 0.05 for r in quoted)  # stalled, as the README says
  assert ("returns {:.1f} ± {:.1f} and {:.1f} ± {:.1f}".format(
      quoted[0]["return_mean"], quoted[0]["return_std"], quoted[1]["return_mean"],
      quoted[1]["return_std"]) in text)
