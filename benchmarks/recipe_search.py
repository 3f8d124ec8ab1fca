"""A grid of imitation-recipe configurations for one task as one vmapped program, under a
wall-clock limit, ranked by normalised score.

Static ingredients (sizes, switches) are ``--static`` and fix the program; traced scalars
(learning rates, clip norms, penalty weights, k) are ``--grid``, and every combination,
times ``--k`` and ``--seeds``, is one run of the vmapped sweep. Several static variants are
several processes, side by side on one card (``--mem-fraction``). Writes
``benchmarks/results/recipe_search_<task's file name>_<tag>-<card>.{md,json}``: per
configuration the final and best normalised score (mean over seeds), env steps and seconds
to 0.9, and the oscillation (std over chunks) in the last 20% of the run.

  python benchmarks/recipe_search.py --env hopper --tag base --total-steps 5000000
  python benchmarks/recipe_search.py --env hopper --tag small \\
      --static num_envs=1024,unroll_length=10,num_unrolls=1,disc_hidden=64x64 \\
      --grid "learning_rate=3e-4,3e-5;max_grad_norm=inf,0.5" --k 0,10 --seeds 2
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import shlex
import sys
import time
from pathlib import Path

import jax
import numpy as np
import tyro

import common
from cgail_jax import envs, recipes
from cgail_jax.data import demos, scores
from cgail_jax.host import build, cli, records, runner
from cgail_jax.host.config import RunConfig
from cgail_jax.host.settings import imitation_recipe, resolve
from cgail_jax.step import iterations_per_chunk

PPO_STATIC = {f.name for f in dataclasses.fields(recipes.PPOConfig)}
ADV_STATIC = {f.name for f in dataclasses.fields(recipes.AdversarialConfig)} - {
    "algo", "generator_control"}
RECIPE_STATIC = {"fixed_horizon", "matmul_precision"}  # ImitationRecipe's own fields
PPO_TRACED = {f.name for f in dataclasses.fields(recipes.PPOHParams)}
ADV_TRACED = {"disc_learning_rate", "grad_penalty", "grad_penalty_target"}


@dataclasses.dataclass
class Args:
  env: str = "hopper"
  """Task."""
  tag: str = "search"
  """Names the result files: recipe_search_<env>_<tag>."""
  recipe: str = "scratch"
  """The task's recipe the search starts from: scratch (run.py's default, a fresh policy)
  or warm (BC-warm-started; run.py's --recipe)."""
  ppo: str = "recipe"
  """The generator's PPO variant, before --static: recipe (the task's imitation recipe) or
  brax (recipes.BRAX_PPO's fields over it, as train_expert.py --ppo brax)."""
  static: str = ""
  """Static overrides of the task's imitation recipe, comma separated NAME=VALUE: PPOConfig
  fields (num_envs, unroll_length, num_unrolls, num_minibatches, num_epochs, fresh_resets,
  ...), AdversarialConfig fields (disc_hidden as 64x64, disc_updates, disc_batch_size,
  disc_input_norm, replay_size, gradient_penalty, reward, normalize_reward), fixed_horizon,
  matmul_precision (default, high or highest)."""
  grid: str = ""
  """Traced scalars, NAME=V1,V2;NAME=V1,...: every combination is a configuration. Names:
  PPOHParams fields (learning_rate, entropy_cost, max_grad_norm, clip_eps, gae_lambda,
  discount, ...), disc_learning_rate, grad_penalty, grad_penalty_target."""
  k: str = "0,10"
  """Controller gains, each a configuration of its own."""
  seeds: int = 2
  first_seed: int = 0
  """Seeds first_seed .. first_seed + seeds - 1, so a later probe can add seeds to one."""
  total_steps: int = 5_000_000
  """Env steps per run, at most (the wall-clock limit may stop sooner)."""
  chunks: int = 20
  eval_episodes: int = 32
  max_seconds: float = 480.0
  """Stop before a chunk that would pass this wall time (compilation included)."""
  demos: Path | None = None
  init_from_bc: int | None = None
  """Warm-start every run's policy with this many BC steps on the demos (run.py's
  --init-from-bc; default: the task's recipe; 0: off)."""


def parse_value(text: str):
  text = text.strip()
  if "x" in text and all(p.isdigit() for p in text.split("x")):
    return tuple(int(p) for p in text.split("x"))
  lowered = text.lower()
  if lowered in ("true", "false"):
    return lowered == "true"
  for cast in (int, float):
    try:
      return cast(text)
    except ValueError:
      pass
  return text


def parse_static(text: str) -> dict:
  out = {}
  for item in filter(None, (s.strip() for s in text.split(","))):
    name, sep, value = item.partition("=")
    if not sep or name not in PPO_STATIC | ADV_STATIC | RECIPE_STATIC:
      raise ValueError(f"--static {item!r}: expected NAME=VALUE with NAME a PPOConfig or "
                       f"AdversarialConfig field, fixed_horizon or matmul_precision")
    if name == "matmul_precision" and value not in recipes.MATMUL_PRECISIONS:
      raise ValueError(f"--static {item!r}: matmul_precision must be one of "
                       f"{', '.join(recipes.MATMUL_PRECISIONS)}")
    out[name] = parse_value(value)
  return out


def parse_grid(text: str) -> list[dict]:
  axes = []
  for item in filter(None, (s.strip() for s in text.split(";"))):
    name, sep, values = item.partition("=")
    if not sep or name not in PPO_TRACED | ADV_TRACED:
      raise ValueError(f"--grid {item!r}: expected NAME=V1,V2 with NAME a traced scalar "
                       f"({', '.join(sorted(PPO_TRACED | ADV_TRACED))})")
    axes.append([(name, float(v)) for v in values.split(",")])
  return [dict(c) for c in itertools.product(*axes)] if axes else [{}]


def apply_static(recipe: recipes.ImitationRecipe, static: dict) -> recipes.ImitationRecipe:
  ppo = {k: v for k, v in static.items() if k in PPO_STATIC}
  adv = {k: v for k, v in static.items() if k in ADV_STATIC}
  return dataclasses.replace(
      recipe, ppo=dataclasses.replace(recipe.ppo, **ppo),
      adversarial=dataclasses.replace(recipe.adversarial, **adv),
      **{k: static[k] for k in RECIPE_STATIC if k in static})


def with_scalars(hparams, point: dict, k: float):
  ppo = {n: v for n, v in point.items() if n in PPO_TRACED}
  adv = {n: v for n, v in point.items() if n in ADV_TRACED}
  return hparams.replace(ppo=dataclasses.replace(hparams.ppo, **ppo), k=k, **adv)


def summarize(steps: np.ndarray, walls: np.ndarray, norm: np.ndarray) -> dict:
  """One configuration's numbers from its seeds' curves, norm float [seeds, chunks]."""
  mean = norm.mean(0)
  reach = np.nonzero(mean >= 0.9)[0]
  tail = max(1, math.ceil(0.2 * norm.shape[1]))
  return {"final": float(mean[-1]), "best": float(mean.max()),
          "final_seeds": [float(x) for x in norm[:, -1]],
          "steps_to_0.9": int(steps[reach[0]]) if reach.size else None,
          "seconds_to_0.9": float(walls[reach[0]]) if reach.size else None,
          "oscillation": float(norm[:, -tail:].std(1).mean())}


def main(args: Args) -> Path:
  started = time.time()
  commit = cli.git_commit()  # the code this process runs: commits may land meanwhile
  static = {**recipes.ppo_preset(args.ppo), **parse_static(args.static)}
  points = parse_grid(args.grid)
  ks = [float(v) for v in args.k.split(",")]
  cfg = RunConfig(env=args.env, algo="cgail", recipe=args.recipe, k=args.k, seeds=args.seeds,
                  demos=args.demos,
                  eval_episodes=args.eval_episodes, init_from_bc=args.init_from_bc)
  if args.first_seed < 0:
    raise ValueError(f"--first-seed must be >= 0, got {args.first_seed}")
  recipe = apply_static(imitation_recipe(cfg), static)
  settings = resolve(cfg, recipe)
  with settings.precision():  # as run.py's
    expert_data = demos.load(args.env, args.demos)
    meta, expert_data = expert_data.meta, expert_data.replace(meta={})
    raw_env, train_env = envs.make_eval_and_train(args.env, settings.fixed_horizon)
    alg = build.build(settings, train_env, expert_data)
    configs = [(point, k) for point in points for k in ks]
    hparams = [with_scalars(recipe.hparams, point, k) for point, k in configs
               for _ in range(args.seeds)]
    seeds = [s for _ in configs for s in range(args.first_seed, args.first_seed + args.seeds)]
    sweep = runner.place_sweep(alg, hparams, seeds, expert_data, 1)
    iters = iterations_per_chunk(args.total_steps, alg.steps_per_step, args.chunks)
    chunk = runner.chunk_program(alg, iters, sweep)
    eval_all = runner.eval_program(alg, raw_env, args.eval_episodes)
    state, keys = sweep.state, sweep.keys
    # the policies before any training (a warm start's BC score), on a key no chunk uses
    returns = np.asarray(eval_all(state, jax.random.PRNGKey(19_999)).returns)
    start = np.asarray(scores.normalized_score(returns.mean(1)[:len(hparams)], meta))
    print(f"start: best run {start.max():.2f}, mean {start.mean():.2f}", file=sys.stderr)
    start = start.reshape(len(configs), args.seeds)
    steps, walls, curves, chunk_times = [], [], [], []
    for i in range(args.chunks):
      if chunk_times and time.time() - started + min(chunk_times) > args.max_seconds:
        break
      t0 = time.time()
      split = jax.vmap(jax.random.split)(keys)
      state, _ = chunk(sweep.hparams, state, split[:, 1], sweep.expert_data)
      keys = split[:, 0]
      returns = np.asarray(eval_all(state, jax.random.PRNGKey(20_000 + i)).returns).mean(1)
      chunk_times.append(time.time() - t0)
      steps.append((i + 1) * iters * alg.steps_per_step)
      walls.append(time.time() - started)
      curves.append(np.asarray(scores.normalized_score(returns[:len(hparams)], meta)))
      print(f"chunk {i + 1}: {steps[-1]:,} steps, {walls[-1]:.0f} s, best run "
            f"{curves[-1].max():.2f}, mean {curves[-1].mean():.2f}", file=sys.stderr)
    if not curves:
      raise RuntimeError("no chunk finished inside --max-seconds")
    norm = np.stack(curves, 1).reshape(len(configs), args.seeds, -1)
    rows, data = [], []
    for (point, k), per_seed, at_start in zip(configs, norm, start):
      result = summarize(np.asarray(steps), np.asarray(walls), per_seed)
      data.append({"scalars": point, "k": k, "start": float(at_start.mean()), **result})
    order = sorted(range(len(data)), key=lambda j: -data[j]["final"])
    for j in order:
      d = data[j]
      label = ", ".join(f"{n}={v:g}" for n, v in d["scalars"].items()) or "recipe"
      rows.append([label, f"{d['k']:g}", f"{d['start']:.3f}", f"{d['final']:.3f}",
                   " ".join(f"{x:.2f}" for x in d["final_seeds"]), f"{d['best']:.3f}",
                   f"{d['steps_to_0.9']:,}" if d["steps_to_0.9"] else "never",
                   f"{d['seconds_to_0.9']:.0f}" if d["seconds_to_0.9"] else "-",
                   f"{d['oscillation']:.3f}"])
    table = common.markdown_table(
        ["scalars", "k", "start", "final (mean)", "final per seed", "best", "steps to 0.9",
         "s to 0.9", "oscillation (last 20%)"], rows)
    wall = time.time() - started
    static_text = ", ".join(f"{k}={v}" for k, v in static.items()) or "none (the recipe)"
    warm = (f"; policies warm-started by {recipe.init_from_bc:,} BC steps"
            if recipe.init_from_bc else "")
    table = (f"Commit {commit}. Task {args.env}; static overrides: {static_text}{warm}; "
             f"{len(hparams)} runs "
             f"({len(configs)} configurations x {args.seeds} seeds from {args.first_seed}), "
             f"{steps[-1]:,} env steps "
             f"each ({len(steps)} of {args.chunks} chunks), {args.eval_episodes} deterministic "
             f"evaluation episodes per chunk; {wall:.0f} s wall, compilation included "
             f"(first chunk {chunk_times[0]:.0f} s, fastest {min(chunk_times):.0f} s).\n\n"
             + table)
    command = "python benchmarks/recipe_search.py " + shlex.join(sys.argv[1:])
    return common.save_results(
        # a task's file name: playground:CheetahRun's colon would not come back from a device
        f"recipe_search_{envs.file_name(args.env)}_{args.tag}",
        f"Recipe search: {args.env} ({args.tag})",
        table,
        {"static": {k: list(v) if isinstance(v, tuple) else v for k, v in static.items()},
         "recipe": records.recipe_record(settings), "configs": data, "steps": steps,
         "curves": norm.tolist(),  # [configuration, seed, chunk], configurations as "configs"
         "walls": walls, "commit": commit, "wall_s": wall}, command)


if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: print(main(tyro.cli(Args, description=__doc__)))))
