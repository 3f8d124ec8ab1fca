"""Moves whole programs of one reproduce run's task tree into another run's tree of the
same task, each program keeping its own device, date and commit in run.json.

For a task whose methods did not all fit one device command:

    python experiments/merge_results.py --into results/table1/hopper --source /tmp/r/hopper \\
        --programs bc dagger airl

Programs are run.json's: cgail (C-GAIL's gains and GAIL), airl, bc, dagger.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import tyro


from cgail_jax.host import cli
from paper import reproduce


@dataclasses.dataclass
class Args:
  into: Path
  """The tree that receives the programs (results/<task>), rewritten in place."""
  source: Path
  """The tree they come from (another run's <results>/<task>), left as it is."""
  programs: tuple[str, ...]
  """Program names of the source's run.json."""
  force: bool = False
  """Replace a program --into already holds."""


def main(args: Args) -> dict:
  merged = reproduce.merge_programs(args.into, args.source, args.programs, args.force)
  for s in merged["sources"]:
    print(f"{', '.join(s['programs'])}: {s['device']}, {s['date']}, commit {s['commit']}")
  print(f"wrote {args.into}")
  return merged


if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: main(tyro.cli(Args))))
