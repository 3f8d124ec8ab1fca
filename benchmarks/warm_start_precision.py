"""Where a matmul precision breaks a BC warm start: run.py's own warm-started policies made
under one precision and scored under another, every pair of ``--precisions``.

The policies are ``runner.place_sweep``'s init of ``build``'s algorithm (one run per seed,
the keys and BC steps run.py uses), scored as ``start.json`` scores them (``runner``'s
evaluation on ``runner.START_KEY``). On a GPU, JAX's default precision may round float32
matmuls to TF32: HalfCheetah's seed 0 came out of its warm start at -0.084 so, and at 0.969
or more at full float32 (results/recipe_defaults_alone/README.md). A policy made at the
default and scored well at highest says the rounding breaks the rollouts; scored badly, the
clone. On a CPU, whose float32 matmuls are full precision at every setting,
``tf32-emulated`` rounds every matmul's inputs to TF32 (``common.tf32_inputs``) instead.
Writes ``benchmarks/results/warm_start_precision_<task>-<date>-<device>.{md,json}``.

  python benchmarks/warm_start_precision.py --env halfcheetah --seeds 5            # GPU
  python benchmarks/warm_start_precision.py --env halfcheetah --seeds 1 \
      --precisions default,tf32-emulated --eval-episodes 16                         # CPU
"""

from __future__ import annotations

import dataclasses
import shlex
import sys
from pathlib import Path

import jax
import numpy as np
import tyro

import common
from cgail_jax import envs, recipes
from cgail_jax.data import demos, scores
from cgail_jax.host import build, cli, runner
from cgail_jax.host.config import RunConfig


@dataclasses.dataclass
class Args:
  env: str = "halfcheetah"
  """A task whose imitation recipe warm-starts from BC (ant, halfcheetah, walker2d)."""
  seeds: int = 5
  """Seeds 0 .. seeds-1, as run.py's --seed 0 --seeds N."""
  precisions: str = "default,highest"
  """JAX matmul precisions, comma separated (default, high, highest, or tf32-emulated):
  each makes the policies once and scores every set of them."""
  eval_episodes: int = 64
  """Deterministic episodes per policy, as run.py's --eval-episodes."""
  init_from_bc: int | None = None
  """BC steps of the warm start (default: the task's recipe)."""


EMULATED = "tf32-emulated"


def parse_precisions(text: str) -> list[str]:
  names = [p.strip() for p in text.split(",") if p.strip()]
  known = (*recipes.MATMUL_PRECISIONS, EMULATED)
  if not names or any(p not in known for p in names) or len(set(names)) != len(names):
    raise ValueError(f"--precisions {text!r}: expected distinct names among "
                     f"{', '.join(known)}")
  return names


def precision(name: str):
  """The context that traces under precision ``name``."""
  return common.tf32_inputs() if name == EMULATED else build.matmul_precision(name)


def main(args: Args) -> Path:
  precisions = parse_precisions(args.precisions)
  cfg = RunConfig(env=args.env, algo="gail", seeds=args.seeds, eval_episodes=args.eval_episodes,
                  init_from_bc=args.init_from_bc)
  cfg.validate()
  envs.task_spec(args.env)  # an unknown task: its one line before the recipe is read
  recipe = build.imitation_recipe(cfg)
  if not recipe.init_from_bc:
    warm = [t for t, r in recipes.IMITATION.items() if r.init_from_bc]
    raise ValueError(f"--env {args.env!r}: its recipe has no warm start; pick one of "
                     f"{', '.join(warm)} or pass --init-from-bc")
  expert_data = demos.load(args.env)
  meta, expert_data = expert_data.meta, expert_data.replace(meta={})
  raw_env, train_env = envs.make_eval_and_train(args.env, cfg.train_fixed_horizon(recipe))
  alg = build.build(cfg, train_env, expert_data, recipe)
  seeds = list(range(args.seeds))
  cells = {}  # (made under, scored under) -> normalised score per seed
  for made in precisions:
    with precision(made):  # each jit below is a new function: traced under it
      state = runner.place_sweep(alg, [alg.hparams(0.0)] * len(seeds), seeds, expert_data,
                                 1).state
    for scored in precisions:
      with precision(scored):
        returns = runner.eval_program(alg, raw_env, args.eval_episodes)(
            state, jax.random.PRNGKey(runner.START_KEY))
      means = np.asarray(returns)[:len(seeds)].mean(axis=1)
      cells[made, scored] = np.asarray(scores.normalized_score(means, meta), np.float64)
  pairs = list(cells)
  head = ["seed"] + [f"made {m}, scored {s}" for m, s in pairs]
  rows = [[str(i)] + [f"{cells[p][i]:.3f}" for p in pairs] for i in seeds]
  rows.append(["mean (lowest)"] + [f"{cells[p].mean():.3f} ({cells[p].min():.3f})"
                                   for p in pairs])
  table = (f"{args.seeds} seeds of {args.env}'s warm start ({recipe.init_from_bc:,} BC "
           f"steps), normalised score over {args.eval_episodes} deterministic episodes on "
           f"run.py's start key, for each precision the policies were made and scored "
           f"under.\n\n" + common.markdown_table(head, rows))
  command = "python benchmarks/warm_start_precision.py " + shlex.join(sys.argv[1:])
  return common.save_results(
      f"warm_start_precision_{args.env}", f"Warm start under matmul precisions: {args.env}",
      table, {"scores": [{"made": m, "scored": s, "normalized_score": cells[m, s].tolist()}
                         for m, s in pairs],
              "init_from_bc": recipe.init_from_bc, "eval_episodes": args.eval_episodes,
              "commit": cli.git_commit()}, command)


if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: print(main(tyro.cli(Args, description=__doc__)))))
