"""doc_tables' ``search`` layout: a row per configuration of ``benchmarks/recipe_search.py``'s
.json records (its static settings, traced scalars and k, the env steps each run reached, the
final score's seed mean and each seed's)."""

from __future__ import annotations

import json
from pathlib import Path

from paper.run_files import SummaryError

HEADER = ["file", "static", "scalars", "k", "env steps per run (chunks)", "final, seed mean",
          "per seed"]


def search(sources: list[tuple[str, dict]], within: str, folder: Path,
           digits: int) -> tuple[list[str], list[list[str]]]:
  """(header, rows) of ``sources`` (paths of .json records under ``folder / within``, no
  options), each row naming its record's .md."""
  rows = []
  for path, opts in sources:
    if opts or not path.endswith(".json"):
      raise SummaryError(f"search: {path}: a recipe_search .json, without options")
    try:
      data = json.loads((folder / within / path).read_text())
    except (OSError, ValueError) as e:
      raise SummaryError(f"search: {path}: {e}") from None
    static = ",".join(f"{n}={v}" for n, v in data["static"].items()) or "none"
    for c in data["configs"]:
      scalars = ",".join(f"{n}={v:g}" for n, v in c["scalars"].items()) or "recipe"
      rows.append([f"`{Path(within, path).with_suffix('.md')}`", static, scalars,
                   f"{c['k']:g}", f"{data['steps'][-1]:,} ({len(data['steps'])})",
                   f"{c['final']:.{digits}f}",
                   " ".join(f"{x:.2f}" for x in c["final_seeds"])])
  return HEADER, rows
