"""docs/recipes.md's tables of per-task defaults are recipes.IMITATION and
recipes.WARM_START, the code they describe (a recipe changed without its row, or the
reverse, fails here); docs/recipes.md and the README fit a page."""

from cgail_jax import envs, recipes

from conftest import ROOT


def documented_rows(heading: str, end: str) -> dict[str, list[str]]:
  """The rows of the first table between two headings of docs/recipes.md, by task."""
  text = (ROOT / "docs" / "recipes.md").read_text()
  section = text[text.index(heading):text.index(end)]
  lines = [line for line in section.splitlines() if line.startswith("| ")]
  header, *rows = [[c.strip() for c in line.strip("|").split("|")] for line in lines]
  assert header[0] == "task"
  return {row[0]: row[1:] for row in rows}


def expected_row(recipe: recipes.ImitationRecipe) -> list[str]:
  bc, ppo = recipe.init_from_bc, recipe.ppo
  return [f"BC ({bc:,} steps)" if bc else "scratch",
          "brax's" if ppo.action_squash == "tanh" else "the expert's",
          f"{ppo.num_envs} x {ppo.unroll_length} x {ppo.num_unrolls}",
          f"{recipe.hparams.ppo.learning_rate:g}",
          f"{recipe.hparams.ppo.entropy_cost:g}",
          f"{ppo.policy_min_std:g}",
          "running" if ppo.normalize_observations else "BC's, kept",
          recipe.adversarial.disc_input.replace("_", "-"),
          f"{recipe.hparams.grad_penalty:g}" if recipe.adversarial.gradient_penalty else "off",
          f"{recipe.total_steps:,}",
          recipe.matmul_precision or "JAX's default"]


def test_the_defaults_table_is_the_recipes_of_every_paper_task():
  rows = documented_rows("## The defaults", "### Warm-started")
  assert sorted(rows) == sorted(envs.PAPER_TASKS)
  for task in envs.PAPER_TASKS:
    assert rows[task] == expected_row(recipes.IMITATION[task]), task


def test_the_warm_started_table_is_recipes_warm_start():
  rows = documented_rows("### Warm-started", "## Why")
  assert sorted(rows) == sorted(recipes.WARM_START)
  for task, recipe in recipes.WARM_START.items():
    assert rows[task] == expected_row(recipe), task


def test_recipes_fits_on_a_page():
  assert len((ROOT / "docs" / "recipes.md").read_text().splitlines()) <= 150


def test_the_readme_fits_150_lines_and_names_no_path_outside_the_repository():
  import re
  text = (ROOT / "README.md").read_text()
  assert len(text.splitlines()) <= 150
  assert not re.findall(r"(?:^|[\s`(])/(?:work|tmp|root|home|shared|mnt)\b", text)
