"""results/fixed_horizon/ holds what its README says: Walker2d's 20-run command at the fixed
horizon, at today's Walker2d recipe otherwise, stopped by its time limit after 19 chunks
(its tables: tests/test_doc_tables.py)."""

import json
import re

from cgail_jax.host import records
from cgail_jax.host.settings import resolve

from conftest import ROOT

FOLDER = ROOT / "results" / "fixed_horizon"


def test_the_run_is_the_20_run_command_at_the_fixed_horizon_on_todays_recipe():
  config = json.loads((FOLDER / "walker2d" / "config.json").read_text())
  args = config["args"]
  assert (args["env"], args["algo"], args["k"], args["seeds"], args["seed"]) == (
      "walker2d", "cgail", "0,0.1,1,10", 5, 0)
  assert config["fixed_horizon"] is True and config["recipe"]["fixed_horizon"] is True
  # the recipe then in force made the fixed horizon Walker2d's default: with it as a flag,
  # today's recipe is the one the run trained with
  flags = records.flags_from(dict(config, args=dict(args, fixed_horizon=True)))
  assert records.recipe_changes(resolve(flags), records.migrate(config)["recipe"]) == []
  done = json.loads((FOLDER / "walker2d" / "eval.json").read_text())
  # the 548-s limit stopped it after 19 chunks, as its README says; 4 k x 5 seeds
  assert (done["chunks"], done["chunks_done"], len(done["runs"])) == (20, 19, 20)
  assert done["device"].startswith("1x NVIDIA H200")


def test_every_search_the_readme_cites_ran_at_the_fixed_horizon():
  readme = (FOLDER / "README.md").read_text()
  names = sorted(set(re.findall(r"recipe_search_\S+?\.json", readme)))
  assert len(names) == 16  # every search block's files, H100 and H200 jobs alike
  for name in names:
    data = json.loads((ROOT / "benchmarks" / "results" / name).read_text())
    assert data["recipe"]["fixed_horizon"] or data["static"].get("fixed_horizon"), name
