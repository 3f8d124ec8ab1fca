"""The BC warm start of a task's imitation recipe over many seeds, as run.py makes it.

Each seed's policy is cloned with the keys and steps ``run.py``'s init uses (the recipe's
``init_from_bc`` steps of ``recipes.BC``'s batch and learning rate), all seeds as one
vmapped program; then its std and the squared error of its mean on demo states are read,
and how often the loss spiked after the first 10,000 steps. ``--tf32`` rounds the inputs of every
matmul the clone traces (flax's Dense layers: the policy) to TF32's 10-bit mantissa, as a
GPU's default precision does, to see whether that alone makes a clone fail. Writes
``benchmarks/results/bc_warm_start_seeds_<task>[_tf32]-<date>-<device>.{md,json}``.

  python benchmarks/bc_warm_start_seeds.py --env halfcheetah --seeds 64 [--tf32]
"""

from __future__ import annotations

import contextlib
import dataclasses
import shlex
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import tyro

import common
from cgail_jax import recipes
from cgail_jax.baselines import BC, BCConfig, BCHParams
from cgail_jax.data import demos
from cgail_jax.host import cli


@dataclasses.dataclass
class Args:
  env: str = "halfcheetah"
  """A task whose imitation recipe warm-starts from BC (ant, halfcheetah, walker2d)."""
  seeds: int = 64
  """Seeds 0 .. seeds-1, as run.py's --seed 0 --seeds N."""
  tf32: bool = False
  """Round the policy's matmul inputs to TF32 (10 mantissa bits) while tracing."""
  failed_std: float = 0.05
  """A clone counts as failed above this mean std ..."""
  failed_mse: float = 0.02
  """... or above this squared error of its mean on demo states (per state, summed over
  action dimensions)."""


def tf32_matmuls(on: bool):
  """While tracing, every matmul takes its float32 inputs rounded to TF32
  (``common.tf32_inputs``; off: nothing changes)."""
  return common.tf32_inputs() if on else contextlib.nullcontext()


def main(args: Args) -> Path:
  recipe = recipes.IMITATION.get(args.env)
  if recipe is None or not recipe.init_from_bc:
    warm = [t for t, r in recipes.IMITATION.items() if r.init_from_bc]
    raise ValueError(f"--env {args.env!r}: expected a task whose recipe warm-starts from BC "
                     f"({', '.join(warm)})")
  if args.seeds < 1:
    raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
  bc_recipe = recipes.BC[args.env]
  expert = demos.load(args.env).replace(meta={})
  bc = BC.create(BCConfig.from_ppo(recipe.ppo, batch_size=bc_recipe.batch_size),
                 expert.action.shape[-1])
  hparams = BCHParams(learning_rate=bc_recipe.learning_rate,
                      entropy_weight=bc_recipe.entropy_weight,
                      l2_weight=bc_recipe.l2_weight).as_arrays()
  obs, action = expert.obs[:4096], jnp.clip(expert.action[:4096], -1.0, 1.0)

  def clone(seed):
    init_key = jax.random.split(jax.random.PRNGKey(seed))[0]  # runner.place_sweep's
    _, k_bc, k_fit = jax.random.split(init_key, 3)            # build's init
    state, metrics = bc.train_steps(hparams, bc.init(k_bc, expert), k_fit, expert,
                                    recipe.init_from_bc)
    mean, log_std = bc.policy.apply(state.params, state.obs_stats.normalize(obs))
    mse = jnp.mean(jnp.sum((jnp.clip(mean, -1.0, 1.0) - action) ** 2, axis=-1))
    return jnp.exp(log_std).mean(), mse, metrics["bc/loss"]

  with tf32_matmuls(args.tf32):
    std, mse, loss = jax.device_get(jax.jit(jax.vmap(clone))(jnp.arange(args.seeds)))
  spikes = (np.asarray(loss)[:, 10_000:] > 0).sum(axis=1)
  failed = [i for i in range(args.seeds)
            if std[i] > args.failed_std or mse[i] > args.failed_mse]
  rows = [f"| {i} | {std[i]:.4f} | {mse[i]:.4f} | {spikes[i]} |" for i in range(args.seeds)]
  table = (f"{args.seeds} seeds of {args.env}'s warm start ({recipe.init_from_bc:,} BC steps, "
           f"batch {bc_recipe.batch_size}, lr {bc_recipe.learning_rate:g}"
           f"{', TF32-rounded matmul inputs' if args.tf32 else ''}): "
           f"{len(failed)} failed (std > {args.failed_std:g} or error > {args.failed_mse:g}"
           f"{': seeds ' + ', '.join(map(str, failed)) if failed else ''}); final std "
           f"{std.min():.4f}-{std.max():.4f}, error {mse.min():.4f}-{mse.max():.4f}; "
           f"{int((spikes > 0).sum())} seeds with a step of loss > 0 after step 10,000 "
           f"(at most {int(spikes.max())} such steps).\n\n"
           "| seed | final std (mean) | squared error of the mean | steps of loss > 0 after 10k |\n"
           "|---|---|---|---|\n" + "\n".join(rows))
  command = "python benchmarks/bc_warm_start_seeds.py " + shlex.join(sys.argv[1:])
  return common.save_results(
      f"bc_warm_start_seeds_{args.env}{'_tf32' if args.tf32 else ''}",
      f"BC warm start over seeds: {args.env}", table,
      {"std": std.tolist(), "mse": mse.tolist(), "spikes": spikes.tolist(), "failed": failed,
       "commit": cli.git_commit()}, command)


if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: print(main(tyro.cli(Args, description=__doc__)))))
