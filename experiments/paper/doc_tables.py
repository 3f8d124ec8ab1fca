"""Tables about committed runs, computed from the runs' files and kept in a Markdown document
between marker comments, so that no number a document quotes can drift from its files.

A marked block (the table between the markers is this module's output; never edit it)::

    <!-- summary LAYOUT key=value ...
    SOURCE | key=value | ...
    SOURCE | ...
    -->
    | the table |
    <!-- /summary -->

or, for sources without options of their own, on one line:
``<!-- summary LAYOUT key=value ... SOURCE SOURCE ... -->``.

Each SOURCE line names a path relative to the document's folder (or to the table's ``in=``
folder), or several paths separated by spaces, and after ``|`` their options. A path is a
run.py run directory, a results-tree task directory, a run.py metrics.csv or a
generator-control report's .json (``run_files`` reads them). Options: ``label=`` (its name
in the table; default the folder's name), ``seeds=`` (``1-4`` or ``0,2``: only those
seeds), ``program=`` (a results tree's: only the methods that program made), ``job=FILE:WHAT``
(the job file's line ``WHAT: exit RC at S s``, which gives the process's wall time,
``wall``; ``job=FILE`` alone takes the line ``run.py TASK``, as ``benchmarks/recipe_job.sh``
writes it).

LAYOUT and its options:

* ``grid`` (the default): a row per source; first its ``cols=`` (facts about the program:
  ``SOURCE_STATS``), then a column per group (k, or method) holding ``cell=`` (a
  ``GROUP_STATS`` name, default ``mean_low``; ``none``: no group columns). ``groups=k=0,k=10``
  picks and orders groups.
* ``transpose``: a row per group, a column per source, each cell ``cell=``.
* ``groups``: a row per (source, group) with ``cols=`` (group stats, or source stats shown on
  a source's first row).
* ``phase``: a row per source (and one pooling them), a column per quarter of the envs'
  shared episode clock (``episode=`` steps, default 1000): on a task that never terminates
  every env of a run starts at step 0 and restarts at the time limit in the same iteration,
  so an evaluation made after E env steps per run sits E / num_envs (config.json's) steps
  into that clock. Evaluations after the first restart only; each cell counts those that
  stalled (score below ``stall=``, default 0.05) and gives their mean. Run directories only.
* ``claims``: C-GAIL against GAIL on the same seeds, a row per k, from one run.py run
  directory (``run_claims``; takes no options).
* ``search``: a row per configuration of ``benchmarks/recipe_search.py``'s .json records, one
  per source, without options (``search_table``).
* ``curve``: a row per (source, group), a column per evaluation (``evals=1,2,5``: 1-based,
  default all), each cell ``cell=`` (default ``mean``) over the seeds at that evaluation;
  ``rows=evals`` turns it round, a row per evaluation.

Every layout takes ``in=``, ``digits=`` (default 3), ``score=`` (``final``, ``start``: the BC
warm start of ``start.json``, or ``last:NAME``: the per-run metrics.csv column NAME at its
last row) and ``first=`` (the first column's heading). A stat's argument follows a colon:
``stays:0.9``, ``min_mean:2.05M``. For example, the final scores of two run directories
beside the document, with their chunks and the process wall time from recipe_job.sh's log::

    <!-- summary grid cols=chunks,wall first=task
    ant walker2d | job=job.txt
    -->
    <!-- /summary -->

``python experiments/summarize.py DOC`` fills the table in; ``--check`` reports a stale one.
"""

from __future__ import annotations

import difflib
import re
import shlex
from pathlib import Path
from typing import NamedTuple

from paper import phase_table, run_claims, run_files, search_table
from paper.run_files import Group, Source, SummaryError
from paper.table_stats import (GROUP_STATS, group_stat, heading, parse_seeds, source_stat,
                               steps_text)

# benchmarks/recipe_job.sh's job.txt: "<what>: exit <rc> at <s> s", from the command's start;
# a hand-written line may add "(started at <s0> s: <took> s)".
_JOB_LINE = re.compile(r"^(?P<what>.+?): exit \d+ at (?P<at>\d+) s"
                       r"(?: \(started at \d+ s: (?P<took>\d+) s\))?$")

LAYOUTS = ("grid", "transpose", "groups", "curve", "phase", "claims", "search")
BLOCK = re.compile(r"<!-- summary\b(?P<spec>.*?)-->\n(?P<body>.*?)<!-- /summary -->", re.S)
TABLE_OPTIONS = {"cols", "cell", "groups", "digits", "score", "first", "evals", "rows", "in",
                 "episode", "stall"}
SOURCE_OPTIONS = {"label", "seeds", "job", "program"}


class Spec(NamedTuple):
  layout: str
  options: dict[str, str]
  sources: list[tuple[str, dict[str, str]]]  # (path, its options)


def _pairs(tokens: list[str], allowed: set[str], where: str) -> dict[str, str]:
  out = {}
  for token in tokens:
    key, eq, value = token.partition("=")
    if not eq or key not in allowed:
      raise SummaryError(f"{where}: {token!r} is not one of {', '.join(sorted(allowed))}=...")
    out[key] = value
  return out


def parse_spec(text: str) -> Spec:
  """A block's opening comment, without ``<!-- summary`` and ``-->``: the layout, the table's
  options and (optionally) sources without options on the first line; one source line per
  following line. A source option given on the first line (``job=``, ``seeds=``,
  ``program=``) is every source's unless its own line sets it."""
  lines = [line.strip() for line in text.strip().splitlines() if line.strip()]
  if not lines:
    raise SummaryError("an empty summary block: give a layout line and a source per line")
  first = shlex.split(lines[0])
  layout = "grid"
  if first and "=" not in first[0] and first[0] in LAYOUTS:
    layout = first.pop(0)
  options = _pairs([w for w in first if "=" in w], TABLE_OPTIONS | SOURCE_OPTIONS - {"label"},
                   "table option")
  shared = {k: options.pop(k) for k in list(options) if k in SOURCE_OPTIONS}
  sources = [(path, dict(shared)) for path in first if "=" not in path]
  for line in lines[1:]:
    paths, *rest = (part.strip() for part in line.split("|"))
    opts = _pairs(rest, SOURCE_OPTIONS, f"source {paths}")
    if len(paths.split()) > 1 and "label" in opts:
      raise SummaryError(f"source line {paths!r}: one label= for several paths")
    sources += [(path, {**shared, **opts}) for path in paths.split()]
  if not sources:
    raise SummaryError("a summary block with no source")
  return Spec(layout, options, sources)


def load_sources(spec: Spec, folder: Path) -> list[Source]:
  folder = folder / spec.options.get("in", "")
  out = []
  for path, opts in spec.sources:
    seeds = parse_seeds(opts["seeds"]) if "seeds" in opts else None
    source = run_files.load(folder / path, opts.get("label"), seeds,
                            spec.options.get("score", "final"), opts.get("program"))
    if "job" in opts:
      file, sep, what = opts["job"].partition(":")
      if not sep:  # benchmarks/recipe_job.sh's line for run.py on the run's task
        if not source.facts.get("task"):
          raise SummaryError(f"source {path}: job=FILE:WHAT (its task is not recorded)")
        what = f"run.py {source.facts['task']}"
      source.facts["job"] = job_seconds(folder / file, what)
    out.append(source)
  return out


def job_seconds(path: Path, what: str) -> int:
  """The seconds of the line ``what: exit RC at S s`` of a job file: S, the time from the
  job's start, unless the line says how long the command itself took."""
  if not path.is_file():
    raise SummaryError(f"{path}: missing")
  found = []
  for line in path.read_text().splitlines():
    m = _JOB_LINE.match(line.strip())
    if m and m["what"] == what:
      found.append(int(m["took"] or m["at"]))
  if len(found) != 1:
    raise SummaryError(f"{path}: {len(found)} lines '{what}: exit ...', need exactly one")
  return found[0]


def _md(header: list[str], rows: list[list[str]]) -> str:
  lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
  lines += ["| " + " | ".join(row) + " |" for row in rows]
  return "\n".join(lines) + "\n"


def _group_keys(sources: list[Source], chosen: str | None) -> list[tuple[str, str]]:
  """(key, label) of the groups the table shows: ``chosen`` (comma-separated keys, as
  given; a key holding commas, k=1,alpha=0, is written k=1;alpha=0) or every group in order
  of first appearance."""
  seen: dict[str, str] = {}
  for s in sources:
    for g in s.groups:
      seen.setdefault(g.key, g.label)
  if chosen is None:
    return list(seen.items())
  keys = [k.replace(";", ",") for k in chosen.split(",")]
  missing = [k for k in keys if k not in seen]
  if missing:
    raise SummaryError(f"groups {missing} are in no source; they have {list(seen)}")
  return [(k, seen[k]) for k in keys]


def _find(s: Source, key: str) -> Group | None:
  return next((g for g in s.groups if g.key == key), None)


def _list(options: dict, name: str) -> list[str]:
  return [c for c in options.get(name, "").split(",") if c]


def _grid(sources, o, d) -> str:
  cols, cell = _list(o, "cols"), o.get("cell", "mean_low")
  keys = [] if cell == "none" else _group_keys(sources, o.get("groups"))
  header = [o.get("first", "run")] + [heading(c) for c in cols] + [label for _, label in keys]
  rows = []
  for s in sources:
    cells = [source_stat(c, s, d) for c in cols]
    for key, _ in keys:
      g = _find(s, key)
      cells.append("" if g is None else group_stat(cell, g, d))
    rows.append([s.label] + cells)
  return _md(header, rows)


def _transpose(sources, o, d) -> str:
  cell = o.get("cell", "mean_low")
  rows = []
  for key, label in _group_keys(sources, o.get("groups")):
    groups = [_find(s, key) for s in sources]
    rows.append([label] + ["" if g is None else group_stat(cell, g, d) for g in groups])
  return _md([o.get("first", "runs")] + [s.label for s in sources], rows)


def _stat(c: str, s: Source, g: Group, first_row: bool, d: int) -> str:
  if c.partition(":")[0] in GROUP_STATS:
    return group_stat(c, g, d)
  return source_stat(c, s, d) if first_row else ""


def _groups(sources, o, d) -> str:
  cols = _list(o, "cols") or ["mean_std"]
  keys = _group_keys(sources, o.get("groups"))
  rows = []
  for s in sources:
    shown = [g for g in (_find(s, k) for k, _ in keys) if g is not None]
    for i, g in enumerate(shown):
      rows.append([s.label if i == 0 else "", g.label] + [_stat(c, s, g, i == 0, d)
                                                         for c in cols])
  return _md([o.get("first", "run"), "runs"] + [heading(c) for c in cols], rows)


def _evaluations(groups: list[Group], o) -> list[int]:
  steps = groups[0].steps
  for g in groups[1:]:
    if list(g.steps) != list(steps):
      raise SummaryError(f"group {g.key} was evaluated at other env steps than {groups[0].key}")
  if "evals" not in o:
    return list(range(len(steps)))
  try:
    picked = [int(i) - 1 for i in o["evals"].split(",")]
  except ValueError:
    raise SummaryError(f"evals={o['evals']!r}: 1-based evaluation numbers") from None
  if any(not 0 <= i < len(steps) for i in picked):
    raise SummaryError(f"evals={o['evals']!r}: there are {len(steps)} evaluations")
  return picked


def _at(g: Group, i: int) -> Group:
  """``g`` with its scores at evaluation ``i`` as the final ones."""
  return g._replace(final=g.curves[:, i])


def _curve(sources, o, d) -> str:
  cell = o.get("cell", "mean")
  keys = _group_keys(sources, o.get("groups"))
  pairs = [(s, g) for s in sources for g in (_find(s, k) for k, _ in keys) if g is not None]
  names = [g.label if len(sources) == 1 else f"{s.label} {g.label}" for s, g in pairs]
  picked = _evaluations([g for _, g in pairs], o)
  steps = pairs[0][1].steps
  if o.get("rows") == "evals":
    rows = [[str(i + 1), steps_text(steps[i])] + [group_stat(cell, _at(g, i), d)
                                                 for _, g in pairs] for i in picked]
    return _md([o.get("first", "evaluation"), "env steps per run"] + names, rows)
  rows = [[name] + [group_stat(cell, _at(g, i), d) for i in picked]
          for name, (_, g) in zip(names, pairs)]
  return _md([o.get("first", "runs")] + [steps_text(steps[i]) for i in picked], rows)


def _claims(spec: Spec, folder: Path) -> str:
  """``run_claims.claims_table`` of the block's one run.py run directory."""
  if len(spec.sources) != 1 or spec.sources[0][1] or spec.sources[0][0].count(" "):
    raise SummaryError("claims: one run directory, without options")
  try:
    return run_claims.claims_table(run_claims.load_program(folder / spec.sources[0][0])) + "\n"
  except (ValueError, OSError) as e:
    raise SummaryError(f"claims: {e}") from None


def render(spec: Spec, folder: Path) -> str:
  """The table a block specifies, computed from its sources' files under ``folder``."""
  try:
    digits = int(spec.options.get("digits", "3"))
  except ValueError:
    raise SummaryError(f"digits={spec.options['digits']!r}: a whole number") from None
  if spec.layout == "claims":
    return _claims(spec, folder)
  if spec.layout == "search":
    return _md(*search_table.search(spec.sources, spec.options.get("in", ""), folder, digits))
  sources = load_sources(spec, folder)
  layout = {"grid": _grid, "transpose": _transpose, "groups": _groups, "curve": _curve,
            "phase": lambda *a: _md(*phase_table.phase(*a))}
  return layout[spec.layout](sources, spec.options, digits)


def update(text: str, folder: Path, where: str = "document") -> str:
  """``text`` with every summary block's table computed afresh."""
  def one(m: re.Match) -> str:
    try:
      table = render(parse_spec(m["spec"]), folder)
    except SummaryError as e:
      line = text.count("\n", 0, m.start()) + 1
      raise SummaryError(f"{where}:{line}: {e}") from None
    return f"<!-- summary{m['spec']}-->\n{table}<!-- /summary -->"
  return BLOCK.sub(one, text)


def blocks(text: str) -> list[re.Match]:
  return list(BLOCK.finditer(text))


def stale(path: Path) -> str:
  """A unified diff of ``path`` against its tables computed afresh; empty when they agree."""
  text = path.read_text()
  fresh = update(text, path.parent, str(path))
  if fresh == text:
    return ""
  return "".join(difflib.unified_diff(text.splitlines(True), fresh.splitlines(True),
                                      f"{path} (committed)", f"{path} (from its runs' files)"))


def unchecked_tables(text: str) -> list[int]:
  """Line numbers of Markdown table rows outside every summary block (and outside code)."""
  inside = [False] * (text.count("\n") + 1)
  for m in BLOCK.finditer(text):
    first, last = text.count("\n", 0, m.start()), text.count("\n", 0, m.end())
    for i in range(first, last + 1):
      inside[i] = True
  out, fenced = [], False
  for i, line in enumerate(text.splitlines()):
    if line.lstrip().startswith("```"):
      fenced = not fenced
    elif not fenced and line.lstrip().startswith("|") and not inside[i]:
      out.append(i + 1)
  return out


def documents(root: Path) -> list[Path]:
  """The Markdown files under ``root`` (outside hidden folders) that hold a summary block."""
  found = [p for p in root.rglob("*.md")
           if not any(part.startswith(".") for part in p.relative_to(root).parts)]
  return sorted(p for p in found if blocks(p.read_text()))  # a block, not its name in prose


__all__ = ["LAYOUTS", "Spec", "SummaryError", "blocks", "documents", "parse_spec", "render",
           "stale", "unchecked_tables", "update"]
