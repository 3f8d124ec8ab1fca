"""The repository's house rules that files can show, checked on the files alone (no jax):
no Markdown document points to an issue tracker the repository does not have; results/ is
a short index of entries named by what they are; benchmarks/results/ is indexed and holds
one record per benchmark, task and card (``benchmarks/common.save_results``)."""

import re
import subprocess

from conftest import ROOT

MAX_RESULT_ENTRIES = 8  # the index counts


def tracked(*patterns: str) -> list[str]:
  """Tracked paths (git ls-files) matching ``patterns``, relative to the repository."""
  out = subprocess.run(["git", "ls-files", "--", *patterns], cwd=ROOT, check=True,
                       capture_output=True, text=True).stdout
  return out.splitlines()


def test_no_markdown_document_cites_an_issue_by_number():
  pattern = re.compile(r"\bissues?\s*#?\d+", re.IGNORECASE)
  hits = [f"{path}:{n}: {line.strip()}" for path in tracked("*.md")
          for n, line in enumerate((ROOT / path).read_text().splitlines(), 1)
          if pattern.search(line)]
  assert not hits, "say what the work was instead:\n" + "\n".join(hits)


def index_names(readme: str) -> set[str]:
  """The names in backticks in the first cell of each row of a Markdown table."""
  cells = [line.split("|")[1] for line in readme.splitlines() if line.startswith("| ")]
  return {name.rstrip("/") for cell in cells for name in re.findall(r"`([^`]+)`", cell)}


def test_results_holds_at_most_eight_entries_each_with_an_index_row():
  entries = sorted({path.split("/")[1] for path in tracked("results/")})
  assert len(entries) <= MAX_RESULT_ENTRIES, entries
  named = index_names((ROOT / "results" / "README.md").read_text())
  assert set(entries) <= named, f"entries without an index row: {set(entries) - named}"


def test_benchmark_records_are_indexed_and_named_without_date_or_number():
  names = sorted({path.split("/")[2] for path in tracked("benchmarks/results/")})
  assert "README.md" in names
  named = index_names((ROOT / "benchmarks" / "results" / "README.md").read_text())
  assert set(names) - {"README.md"} <= named, set(names) - {"README.md"} - named
  stems = [re.sub(r"\.(md|json)$", "", name) for name in names]
  assert not [s for s in stems if re.search(r"-\d+$|\d{4}-\d{2}-\d{2}", s)]
