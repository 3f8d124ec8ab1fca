"""What a run.py chunk costs in training and in its evaluation, on one task's default program.

run.py's program (``--k 0,0.1,1,10 --seeds 5`` by default: 20 runs vmapped, the task's
recipe and matmul precision) is built as ``runner.run`` builds it; then one chunk's training
(``--chunks``' share of the recipe's budget) and one evaluation (``--eval-episodes``
deterministic episodes per run) are each timed ``--repeats`` times after their compilation.
Their ratio says how much of a run's wall time goes to the evaluations after every chunk,
the part that fewer evaluations could save (issue 42's GPU-time bar). Writes
``benchmarks/results/chunk_vs_eval_<task>-<date>-<device>.{md,json}``.

  python benchmarks/chunk_vs_eval.py --env walker2d                       # GPU
  python benchmarks/chunk_vs_eval.py --env pointmass --k 0 --seeds 1      # CPU smoke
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
from cgail_jax import envs
from cgail_jax.data import demos
from cgail_jax.host import build, cli, loop, runner
from cgail_jax.host.config import RunConfig


@dataclasses.dataclass
class Args:
  env: str = "walker2d"
  k: str = "0,0.1,1,10"
  """Controller gains, as run.py's --k."""
  seeds: int = 5
  chunks: int = 20
  """run.py's --chunks: a chunk trains this share of the recipe's budget."""
  eval_episodes: int = 64
  repeats: int = 3
  """Timed calls of each program after the first (compiling) one."""


def timed(fn, repeats: int) -> tuple[float, list[float]]:
  """(seconds of the first call, compilation included; seconds of each later call)."""
  times = [common.timed(fn)[1] for _ in range(repeats + 1)]
  return times[0], times[1:]


def main(args: Args) -> Path:
  if args.repeats < 1:
    raise ValueError(f"--repeats must be >= 1, got {args.repeats}")
  cfg = RunConfig(env=args.env, algo="cgail", k=args.k, seeds=args.seeds, chunks=args.chunks,
                  eval_episodes=args.eval_episodes)
  cfg.validate()
  envs.task_spec(args.env)  # an unknown task: its one line before the demos are looked for
  expert_data = demos.load(args.env).replace(meta={})
  raw_env, train_env = envs.make_eval_and_train(args.env, cfg.train_fixed_horizon())
  precision = cfg.run_matmul_precision()
  with build.matmul_precision(precision):
    alg = build.build(cfg, train_env, expert_data)
    pairs = runner.run_grid(cfg)
    sweep = runner.place_sweep(alg, [alg.hparams(k, a) for k, a, _ in pairs],
                               [s for _, _, s in pairs], expert_data, 1)
    iters = loop.iterations_per_chunk(alg.default_total, alg.steps_per_step, args.chunks)
    chunk = runner.chunk_program(alg, iters)
    eval_all = runner.eval_program(alg, raw_env, args.eval_episodes)
    keys = jax.vmap(lambda k: jax.random.split(k)[1])(sweep.keys)
    train_first, train = timed(
        lambda: chunk(sweep.hparams, sweep.state, keys, sweep.expert_data)[0], args.repeats)
    eval_first, evals = timed(lambda: eval_all(sweep.state, jax.random.PRNGKey(10_000)),
                              args.repeats)
  train_s, eval_s = float(np.median(train)), float(np.median(evals))
  steps = iters * alg.steps_per_step
  table = common.markdown_table(
      ["program", "first call s (compilation included)", "later calls s", "median s"],
      [[f"training: {iters} iterations, {steps:,} env steps a run", f"{train_first:.2f}",
        " ".join(f"{t:.2f}" for t in train), f"{train_s:.2f}"],
       [f"evaluation: {args.eval_episodes} episodes a run", f"{eval_first:.2f}",
        " ".join(f"{t:.2f}" for t in evals), f"{eval_s:.2f}"]])
  table = (f"{args.env}, {len(pairs)} runs in one program (--k {args.k} --seeds "
           f"{args.seeds}), the recipe's budget in {args.chunks} chunks, matmul precision "
           f"{precision or 'JAX default'}. The evaluation is {eval_s / train_s:.2f}x a "
           f"chunk's training, {eval_s / (train_s + eval_s):.0%} of a chunk with both.\n\n"
           + table)
  command = "python benchmarks/chunk_vs_eval.py " + shlex.join(sys.argv[1:])
  return common.save_results(
      f"chunk_vs_eval_{args.env}", f"A chunk's training against its evaluation: {args.env}",
      table, {"runs": len(pairs), "iterations": iters, "env_steps_per_run": steps,
              "train_s": train, "train_first_s": train_first, "eval_s": evals,
              "eval_first_s": eval_first, "eval_episodes": args.eval_episodes,
              "matmul_precision": precision, "commit": cli.git_commit()}, command)


if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: print(main(tyro.cli(Args, description=__doc__)))))
