"""What the host loop spends between chunks, apart from training: one chunk's checkpoint of a
20-run program's env states, and one redraw of curves.png.

The env state is the task's reset state broadcast to ``--envs`` envs (20 runs x 2048 by
default, the from-scratch 2048-env programs), its floats replaced by noise so that the
checkpoint's compression sees data like a run's. The curves are drawn from a copy of
``--run`` (a committed run.py run directory), so its own curves.png stays as committed.

  python benchmarks/host_overheads.py
  python benchmarks/host_overheads.py --task ant --repeats 2 --no-save
"""

from __future__ import annotations

import dataclasses
import shlex
import shutil
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np
import tyro

import common

from cgail_jax import checkpoint, envs
from cgail_jax.host import cli, curves

RUN = common.RESULTS / "recipe_job_o-h200" / "run_walker2d"


@dataclasses.dataclass
class Args:
  task: str = "walker2d"
  """The task whose env state is checkpointed."""
  envs: int = 20 * 2048
  """Envs in the checkpointed state (runs x envs per run)."""
  repeats: int = 3
  """Saves and draws timed, each."""
  run: Path = RUN
  """A run.py run directory (metrics.csv) whose curves are drawn."""
  save: bool = True
  """Write benchmarks/results/host_overheads-<card>.{md,json}."""


def env_state(task: str, n: int):
  """The task's reset state as ``n`` envs: floats as noise, the rest as the reset's."""
  env = envs.make(task)
  state = jax.jit(env.reset)(jax.random.PRNGKey(0))
  rng = np.random.default_rng(0)

  def widen(x):
    x = np.asarray(x)
    if x.dtype.kind == "f":
      return rng.standard_normal((n, *x.shape)).astype(x.dtype)
    return np.broadcast_to(x, (n, *x.shape)).copy()

  return jax.tree.map(widen, state)


def seconds(fn, repeats: int) -> list[float]:
  out = []
  for i in range(repeats):
    start = time.perf_counter()
    fn(i)
    out.append(time.perf_counter() - start)
  return out


def main(args: Args) -> Path | None:
  if not (args.run / "metrics.csv").is_file():
    raise FileNotFoundError(f"{args.run}/metrics.csv: not a run directory with metrics")
  state = env_state(args.task, args.envs)
  size = sum(np.asarray(x).nbytes for x in jax.tree.leaves(state))
  with tempfile.TemporaryDirectory() as tmp:
    save_s = seconds(lambda i: checkpoint.save_pytree(Path(tmp) / f"c{i}", state),
                     args.repeats)
    written = sum(f.stat().st_size for f in (Path(tmp) / "c0").rglob("*") if f.is_file())
    run = Path(tmp) / "run"
    shutil.copytree(args.run, run)
    draw_s = seconds(lambda i: curves.plot(run), args.repeats)
  fmt = lambda xs: ", ".join(f"{x:.2f}" for x in xs)
  rows = [[f"checkpoint of {args.task}'s env state, {args.envs:,} envs "
           f"({size / 1e6:.0f} MB in memory, {written / 1e6:.0f} MB on disk)", fmt(save_s)],
          [f"curves.png from {args.run.name}/metrics.csv", fmt(draw_s)]]
  table = common.markdown_table(["what", "seconds, each repeat"], rows)
  print(table)
  if not args.save:
    return None
  return common.save_results(
      "host_overheads", "Host-loop work between chunks: a checkpoint and a curves redraw",
      table, {"task": args.task, "envs": args.envs, "state_bytes": size,
              "written_bytes": written, "save_s": save_s, "draw_s": draw_s,
              "run": str(args.run.relative_to(common.RESULTS.parent))
              if args.run.is_relative_to(common.RESULTS.parent) else str(args.run)},
      shlex.join(["python", *sys.argv]))


if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: main(tyro.cli(Args, description=__doc__))))
