"""benchmarks/recipe_search.py without a run: its --static and --grid parsing, the recipe
and scalars they give, the table's numbers against a hand computation, and user errors as
one ``error:`` line before anything compiles."""

import numpy as np
import pytest
import recipe_search as search  # benchmarks/ is on pytest's pythonpath (pyproject)

from cgail_jax import recipes
from cgail_jax.host import cli


def test_static_values_parse_to_sizes_switches_and_numbers():
  static = search.parse_static("disc_hidden=64x64, normalize_observations=false,"
                               "num_envs=256,fixed_horizon=true,reward=logit,policy_min_std=0.2")
  assert static == {"disc_hidden": (64, 64), "normalize_observations": False, "num_envs": 256,
                    "fixed_horizon": True, "reward": "logit", "policy_min_std": 0.2}
  recipe = search.apply_static(recipes.IMITATION["hopper"], static)
  assert recipe.adversarial.disc_hidden == (64, 64) and recipe.adversarial.reward == "logit"
  assert (recipe.ppo.num_envs, recipe.ppo.normalize_observations) == (256, False)
  assert recipe.fixed_horizon and recipe.ppo.policy_min_std == 0.2
  assert search.apply_static(recipes.IMITATION["hopper"], {}) == recipes.IMITATION["hopper"]
  # the recipe's precision, which main traces under, as run.py does
  assert search.apply_static(recipes.IMITATION["hopper"], search.parse_static(
      "matmul_precision=highest")).matmul_precision == "highest"


def test_grid_is_every_combination_of_the_traced_scalars():
  points = search.parse_grid("learning_rate=3e-4,3e-5; max_grad_norm=inf,0.5;grad_penalty=1")
  assert len(points) == 4
  assert points[0] == {"learning_rate": 3e-4, "max_grad_norm": float("inf"), "grad_penalty": 1.0}
  assert {(p["learning_rate"], p["max_grad_norm"]) for p in points} == {
      (3e-4, float("inf")), (3e-4, 0.5), (3e-5, float("inf")), (3e-5, 0.5)}
  assert search.parse_grid("") == [{}]
  hp = search.with_scalars(recipes.IMITATION["walker2d"].hparams,
                           {"learning_rate": 1e-5, "disc_learning_rate": 2e-4}, 10.0)
  assert (hp.ppo.learning_rate, hp.disc_learning_rate, hp.k) == (1e-5, 2e-4, 10.0)


@pytest.mark.parametrize("parse, text, flag", [
    ("parse_static", "num_env=256", "--static 'num_env=256'"),
    ("parse_static", "num_envs", "--static 'num_envs'"),
    ("parse_static", "matmul_precision=tf32", "--static 'matmul_precision=tf32'"),
    ("parse_grid", "num_envs=1,2", "--grid 'num_envs=1,2'"),
])
def test_unknown_names_are_refused_naming_the_item(parse, text, flag):
  with pytest.raises(ValueError, match=flag):
    getattr(search, parse)(text)


def test_summary_numbers_match_a_hand_computation():
  steps, walls = np.array([10, 20, 30, 40, 50]), np.array([1.0, 2.0, 3.0, 4.0, 5.0])
  norm = np.array([[0.5, 0.85, 1.0, 0.9, 0.7],
                   [0.7, 1.0, 0.9, 0.7, 1.1]])  # seed means 0.6 0.925 0.95 0.8 0.9
  out = search.summarize(steps, walls, norm)
  assert out["final"] == pytest.approx(0.9) and out["best"] == pytest.approx(0.95)
  assert out["final_seeds"] == [0.7, 1.1]
  assert (out["steps_to_0.9"], out["seconds_to_0.9"]) == (20, 2.0)
  assert out["oscillation"] == 0.0  # the last 20% of 5 chunks is one chunk: no spread
  tail = search.summarize(steps, walls, np.concatenate([norm, norm], 1))  # 10 chunks: 2
  assert tail["oscillation"] == pytest.approx(np.mean([np.std([0.9, 0.7]),
                                                       np.std([0.7, 1.1])]))
  never = search.summarize(steps, walls, norm * 0.5)
  assert never["steps_to_0.9"] is None and never["seconds_to_0.9"] is None


def test_a_negative_first_seed_is_one_line_before_anything_runs(capsys):
  args = search.Args(env="pointmass", first_seed=-1)
  assert cli.guarded(lambda: search.main(args)) == 2
  err = capsys.readouterr().err
  assert err.count("\n") == 1 and "--first-seed must be >= 0, got -1" in err
