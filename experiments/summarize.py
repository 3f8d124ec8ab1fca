"""Recomputes the tables between ``<!-- summary ... -->`` and ``<!-- /summary -->`` in
Markdown documents from the committed runs' files (eval.json, metrics.csv, config.json,
start.json, results trees), in place; ``experiments/paper/doc_tables.py`` has the marker
format, ``experiments/paper/table_stats.py`` every statistic.

    python experiments/summarize.py results/warm_start/README.md
    python experiments/summarize.py --check     # every document: exit 1 if a table is stale
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import tyro

from cgail_jax.host import cli
from paper import doc_tables

ROOT = Path(__file__).resolve().parents[1]


@dataclasses.dataclass
class Args:
  docs: tyro.conf.Positional[tuple[Path, ...]] = ()
  """Markdown files (default: every one in the repository that holds a summary block)."""
  check: bool = False
  """Write nothing; print how each stale table differs and exit 1 if any does."""


def main(args: Args) -> list[Path]:
  """The documents whose tables changed (or, with --check, are stale)."""
  docs = list(args.docs) or doc_tables.documents(ROOT)
  for doc in docs:
    if not doc.is_file():
      raise FileNotFoundError(f"{doc}: no such document")
    if not doc_tables.blocks(doc.read_text()):
      raise ValueError(f"{doc}: holds no <!-- summary ... --> block")
  changed = []
  for doc in docs:
    if args.check:
      diff = doc_tables.stale(doc)
      if diff:
        print(diff, end="")
        changed.append(doc)
      continue
    text = doc.read_text()
    fresh = doc_tables.update(text, doc.parent, str(doc))
    if fresh != text:
      doc.write_text(fresh)
      changed.append(doc)
  verb = "stale" if args.check else "updated"
  print(f"{len(changed)} of {len(docs)} documents {verb}" + "".join(f"\n  {d}" for d in changed))
  if args.check and changed:
    raise SystemExit(1)
  return changed


if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: main(tyro.cli(Args, description=__doc__))))
