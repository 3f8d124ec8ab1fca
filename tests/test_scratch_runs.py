"""results/from_scratch/ holds what its README says: each task's run directory ran the issue's
command (k = 0, 0.1, 1, 10 x 5 seeds, no recipe flag) at the recipe that is today's default
for its task, and finished every chunk. A default changed without a new run fails here."""

import json

import pytest

from cgail_jax import envs
from cgail_jax.host import records
from cgail_jax.host.settings import resolve

from conftest import ROOT

SCRATCH = ROOT / "results" / "from_scratch"
RUNS = sorted(p.parent for p in SCRATCH.glob("*/config.json"))
# flags the command leaves to the recipe (config.json writes some recipe defaults out)
LEFT_TO_THE_RECIPE = ("num_envs", "learning_rate", "entropy_cost", "policy_min_std",
                      "policy_init_std", "fixed_horizon", "normalize_reward",
                      "matmul_precision", "total_steps", "density_steps")


def test_the_folder_holds_paper_tasks():
  assert RUNS and all(p.name in envs.PAPER_TASKS for p in RUNS)


@pytest.mark.parametrize("run", RUNS, ids=lambda p: p.name)
def test_each_run_is_the_issue_command_at_todays_default_recipe(run):
  config = json.loads((run / "config.json").read_text())
  args = config["args"]
  assert (args["env"], args["algo"], args["k"], args["seeds"], args["seed"]) == (
      run.name, "cgail", "0,0.1,1,10", 5, 0)
  assert args.get("recipe", "scratch") == "scratch" and args["preset"] == "default"
  assert args["alpha"] == "0" and args["init_from_bc"] == 0
  for flag in LEFT_TO_THE_RECIPE:
    assert args.get(flag) is None, flag
  recorded = records.migrate(config)
  assert records.recipe_changes(resolve(records.flags_from(recorded)), recorded["recipe"]) == [], (
      run.name)
  done = json.loads((run / "eval.json").read_text())
  assert done["chunks_done"] == done["chunks"] == args["chunks"]
