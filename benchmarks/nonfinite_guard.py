"""What the non-finite guard (``cgail_jax/envs/nonfinite.py``: its check of every env step and
the masks it turns on in training) costs a steady chunk of a 20-run C-GAIL program.

Both programs, with the guard and without, are built in one process at the task's imitation
recipe (its envs per run, and a chunk of its 20-chunk budget), compiled, run once to warm
up, then timed in turn, each continuing from its own last state; a steady chunk is the
median of a program's timed chunks.

  python benchmarks/nonfinite_guard.py --task ant                       # GPU
  python benchmarks/nonfinite_guard.py --task pointmass --runs 2 --num-envs 8 \\
      --iterations 2 --repeats 2 --no-save                              # CPU smoke
"""

from __future__ import annotations

import dataclasses
import shlex
import statistics
import sys

import jax
import numpy as np
import tyro

import common

from cgail_jax import envs
from cgail_jax.data import demos
from cgail_jax.envs import nonfinite
from cgail_jax.host import build, cli, runner
from cgail_jax.host.config import RunConfig
from cgail_jax.host.settings import Settings, resolve
from cgail_jax.step import iterations_per_chunk

CHUNKS = 20  # the runner's default: a chunk is 1/20 of the recipe's budget


@dataclasses.dataclass
class Args:
  task: str = "ant"
  """A task with shipped demos (its recipe's sizes are used)."""
  runs: int = 20
  """Runs vmapped in the program (seeds of C-GAIL at k = 1)."""
  num_envs: int | None = None
  """Envs per run (default: the recipe's)."""
  iterations: int | None = None
  """Training iterations a chunk (default: the recipe's budget over 20 chunks)."""
  repeats: int = 3
  """Chunks timed for each program, after one to warm up."""
  save: bool = True
  """Write benchmarks/results/nonfinite_guard_<task>-<card>.{md,json}."""


def program(args: Args, s: Settings, guard: bool, expert):
  """(compiled chunk, its arguments, seconds to compile) of the program with or without the
  guard."""
  _, train_env = envs.make_eval_and_train(s.flags.env, s.fixed_horizon, guard)
  alg = build.build(s, train_env, expert)
  iterations = args.iterations or iterations_per_chunk(
      s.imitation.total_steps, alg.steps_per_step, CHUNKS)
  pairs = s.runs
  sweep = runner.place_sweep(alg, [alg.hparams(k, a) for k, a, _ in pairs],
                             [seed for _, _, seed in pairs], expert, 1)
  chunk = runner.chunk_program(alg, iterations)
  inputs = [sweep.hparams, sweep.state, sweep.keys, sweep.expert_data]
  compiled, compile_s = common.compile_timed(lambda *a: chunk(*a), *inputs)
  return compiled, inputs, compile_s, iterations * alg.steps_per_step


def main(args: Args):
  s = resolve(RunConfig(env=args.task, algo="cgail", k="1", seeds=args.runs,
                        num_envs=args.num_envs))
  expert = demos.load(args.task).replace(meta={})
  built = {guard: program(args, s, guard, expert) for guard in (False, True)}
  times = {False: [], True: []}
  counts = {False: 0.0, True: 0.0}
  for repeat in range(args.repeats + 1):  # the first: a warm-up, not timed
    for guard, (compiled, inputs, _, _) in built.items():
      (state, metrics), seconds = common.timed(compiled, *inputs)
      inputs[1] = state
      counts[guard] += float(np.sum(jax.device_get(metrics[nonfinite.METRIC])))
      if repeat:
        times[guard].append(seconds)
  steady = {guard: statistics.median(t) for guard, t in times.items()}
  ratio = steady[True] / steady[False]
  steps = built[True][3] * args.runs
  num_envs = s.imitation.ppo.num_envs
  rows = [[name, f"{built[guard][2]:.0f}", ", ".join(f"{t:.3f}" for t in times[guard]),
           f"{steady[guard]:.3f}", f"{steps / steady[guard]:,.0f}", f"{counts[guard]:.0f}"]
          for guard, name in ((False, "without the guard"), (True, "with the guard"))]
  table = common.markdown_table(
      ["program", "compile s", "chunk s, each timed", "steady chunk s", "env steps/s",
       "non-finite steps"], rows)
  table += (f"\n\nWith the guard a steady chunk takes {ratio:.4f}x its time without "
            f"({(ratio - 1) * 100:+.2f}%): {args.runs} runs of {args.task}, "
            f"{num_envs} envs each, "
            f"{built[True][3]:,} env steps per run a chunk, {args.repeats} chunks timed.")
  print(table)
  if not args.save:
    return None
  return common.save_results(
      f"nonfinite_guard_{args.task}", f"The non-finite guard's cost on {args.task}", table,
      {"task": args.task, "runs": args.runs, "num_envs": num_envs,
       "steps_per_run_chunk": built[True][3], "repeats": args.repeats,
       "chunk_s": {"off": times[False], "on": times[True]},
       "steady_chunk_s": {"off": steady[False], "on": steady[True]}, "ratio": ratio,
       "compile_s": {"off": built[False][2], "on": built[True][2]},
       "nonfinite_steps": {"off": counts[False], "on": counts[True]}},
      shlex.join(["python", *sys.argv]))


if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: main(tyro.cli(Args, description=__doc__))))
