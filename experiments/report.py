"""Writes Table 1 (table1.md) and Figure 1 (figure1.png) from a results tree, and prints the
tables.

    python experiments/report.py                        # reads and writes results/table1/
    python experiments/report.py --results results/table1 --out /tmp/report --force

The tree is the one experiments/reproduce.py writes; experiments/paper/results_tree.py
describes it and the statistics. Its task trees are found by what they hold; every other
folder is skipped with one line, and a row whose code, data or recipe hash is not its
task's is refused with one. A table1.md the report wrote (and the figure1.png beside it) is
replaced without --force.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import tyro


from cgail_jax.host import cli
from paper import report


@dataclasses.dataclass
class Args:
  results: Path = Path("results/table1")
  """Results tree: <task>/reference.json and <task>/<method>/eval.json (+ curves.csv)."""
  out: Path | None = None
  """Directory table1.md and figure1.png go to (default: --results)."""
  force: bool = False
  """Replace a table1.md that is not a report's (its first line is not the report's title),
  or a figure1.png with no such table1.md beside it; the report's own are always replaced."""
  threshold: float = report.THRESHOLD
  """Normalised return the learning-speed table waits for the curve to stay above."""


def _made_by_report(table: Path) -> bool:
  """Whether ``table`` is a table1.md this script wrote (its first line is the title)."""
  with table.open(encoding="utf-8", errors="replace") as f:
    return f.readline().rstrip("\n") == report.TITLE


def main(args: Args) -> list[Path]:
  """Loads, renders, writes; returns the paths written. Prints the tables, then one line per
  folder of --results that is not a task tree (``results_tree.survey``: which, and why) and
  one per row refused (``results_tree.accept``: its hashes are not its task's).
  Raises FileExistsError (before reading anything) if an output exists that a report did not
  write and --force is off."""
  out = args.out if args.out is not None else args.results
  paths = [out / report.TABLE_NAME, out / report.FIGURE_NAME]
  ours = paths[0].is_file() and _made_by_report(paths[0])
  existing = [p for p in paths if p.exists() and not ours]
  if existing and not args.force:
    raise FileExistsError(f"{existing[0]}: exists and is not a report's (pass --force to "
                          "replace it, or another --out)")
  tasks, skipped = report.survey(args.results)
  results = report.load_results(args.results, tasks)
  text = report.render_report(results, args.threshold)
  out.mkdir(parents=True, exist_ok=True)
  paths[0].write_text(text)
  report.plot_figure1(results, paths[1])
  print(text, end="")
  notes = skipped + [line for tr in results.values() for line in tr.refused]
  print(*notes, sep="\n", end="\n" * bool(notes))
  print(f"wrote {paths[0]} and {paths[1]}")
  return paths


if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: main(tyro.cli(Args))))
