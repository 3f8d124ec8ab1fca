"""Table 1's job ledger (results/table1/jobs/, experiments/paper/jobs.py): one line per
device command, then their sum, the GPU time of Table 1; with --assemble, a task's tree
written from the ledger, each program from the job that finished it.

    python experiments/table1_jobs.py                         # the ledger and its sum
    python experiments/table1_jobs.py --assemble swimmer      # results/table1/swimmer/
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import tyro

from cgail_jax.host import cli
from paper import jobs


@dataclasses.dataclass
class Args:
  results: Path = Path("results/table1")
  """Table 1's folder: the ledger is its jobs/, the task trees its <task>/."""
  assemble: tuple[str, ...] = ()
  """Tasks whose trees to write from the ledger (every paper program finished in it)."""
  force: bool = False
  """Write a task's tree again where one exists."""


def main(args: Args) -> float:
  ledger = jobs.ledger(args.results)
  for j in ledger:
    tasks = sorted({t.name for t in j.trees})
    print(f"{j.name}: {j.card}, {j.seconds:.0f} s, {', '.join(tasks)} ({j.job_id})")
  total = sum(j.seconds for j in ledger)
  print(f"{len(ledger)} jobs, {total:,.0f} s ({total / 60:.1f} min) of GPU")
  for task in args.assemble:
    print(f"wrote {jobs.assemble(args.results, task, args.force)}")
  return total


if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: main(tyro.cli(Args))))
