"""Committed runs read into one shape, so that a document's tables can be computed from them.

A *source* is one of three things on disk, each read into a ``Source``: a list of
``Group``s (the runs that differ only by seed) and facts about the whole program.

* a run directory as ``experiments/run.py`` writes it: ``eval.json`` (its ``runs``: k,
  alpha, seed, normalised score at the last chunk), ``metrics.csv`` (every evaluation of
  every run, ``eval/normalized_score[k=..,seed=..]``, and the loop's clock ``time/wall_s``),
  ``config.json`` (the resolved recipe) and, after a BC warm start, ``start.json``. One
  group per (k, alpha).
* a task directory of a results tree (``experiments/reproduce.py``; ``results_tree``
  describes it): one group per method, scores normalised with its ``reference.json``.
* a ``metrics.csv`` that ``run.py`` wrote, on its own: its evaluations only.
* a ``<task>.json`` that ``experiments/generator_control_report.py`` wrote: each run's final
  score only, one group per (k, alpha).

Every problem raises ``SummaryError`` with one line naming the file.
"""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path
from typing import NamedTuple

import numpy as np

from paper import results_tree
from paper.stats import seed_curves

SCORE = "eval/normalized_score"
CLOCK = "time/wall_s"
_LABEL = re.compile(r"^(?P<name>[^\[]+)\[(?P<label>[^\]]+)\]$")



class SummaryError(ValueError):
  """A source, a table specification or a document that cannot be summarised."""


class Group(NamedTuple):
  """The runs of one source that differ only by seed."""

  key: str             # "k=0.1" or "k=1,alpha=-0.01" (run.py's labels), a method's folder
  label: str           # what a table shows: "k = 0.1", "C-GAIL k=0.1"
  seeds: np.ndarray    # int64 [S]
  final: np.ndarray    # float64 [S], normalised score at the end (or the chosen score)
  steps: np.ndarray    # int64 [T], env steps per run at each evaluation (T may be 0)
  curves: np.ndarray   # float64 [S, T], normalised score of each seed at each evaluation


class Source(NamedTuple):
  path: Path
  label: str
  groups: list[Group]
  facts: dict          # program-wide facts, see ``_run_facts`` and ``_tree_facts``


def _json(path: Path) -> dict:
  try:
    return results_tree._read_json(path)  # the same checks, the summary's error
  except (FileNotFoundError, ValueError) as e:
    raise SummaryError(str(e)) from None


def parse_label(label: str) -> dict[str, str]:
  """run.py's run label, "k=0.1,seed=3" (or with alpha), as a dict of its fields."""
  try:
    return dict(part.split("=", 1) for part in label.split(","))
  except ValueError:
    raise SummaryError(f"not a run label: {label!r}") from None


def _key(fields: dict[str, str]) -> str:
  return ",".join(f"{k}={v}" for k, v in fields.items() if k != "seed")


def _run_label(key: str, algo: str | None) -> str:
  fields = parse_label(key)
  if algo in ("gail", "airl", "bc", "dagger") and list(fields) == ["k"] and fields["k"] == "0":
    return algo.upper() if algo != "dagger" else "DAgger"
  text = ", ".join(f"{k} = {v}" for k, v in fields.items())
  return text + (" (GAIL)" if algo == "cgail" and fields == {"k": "0"} else "")


def _number(x) -> str:
  return f"{float(x):g}"


def read_metrics(path: Path) -> tuple[list[str], list[dict[str, str]]]:
  """metrics.csv's header and rows, checked to line up."""
  if not path.is_file():
    raise SummaryError(f"{path}: missing")
  with path.open(newline="") as f:
    reader = csv.DictReader(f)
    rows = list(reader)
    header = list(reader.fieldnames or ())
  for n, row in enumerate(rows, start=2):
    if None in row:
      raise SummaryError(f"{path}:{n}: more cells than the header has")
  if "env_steps" not in header:
    raise SummaryError(f"{path}: no env_steps column")
  return header, rows


def _per_run_columns(header: list[str], name: str) -> dict[str, str]:
  """{run label: column} of the per-run columns ``name[label]``."""
  out = {}
  for column in header:
    m = _LABEL.match(column)
    if m and m["name"] == name:
      out[m["label"]] = column
  return out


def _curves(path: Path, header, rows, labels: list[str]) -> tuple[np.ndarray, np.ndarray]:
  """(env steps [T], normalised scores [len(labels), T]) at the rows where every run in
  ``labels`` was evaluated."""
  columns = _per_run_columns(header, SCORE)
  missing = [label for label in labels if label not in columns]
  if missing:
    raise SummaryError(f"{path}: no {SCORE} column for runs {missing}")
  kept = [r for r in rows if all(r[columns[label]] not in ("", None) for label in labels)]
  steps = np.array([int(float(r["env_steps"])) for r in kept], np.int64)
  scores = np.array([[float(r[columns[label]]) for r in kept] for label in labels], np.float64)
  return steps, scores.reshape(len(labels), len(kept))


def _groups(path: Path, header, rows, finals: dict[str, float], algo: str | None,
            seeds: set[int] | None) -> list[Group]:
  """Runs grouped by their label without the seed, in the order they first appear."""
  by_key: dict[str, list[tuple[int, str]]] = {}
  for label in finals:
    fields = parse_label(label)
    if "seed" not in fields:
      raise SummaryError(f"{path}: run {label!r} has no seed")
    seed = int(fields["seed"])
    if seeds is None or seed in seeds:
      by_key.setdefault(_key(fields), []).append((seed, label))
  if not by_key:
    raise SummaryError(f"{path}: no runs{'' if seeds is None else f' with seeds {sorted(seeds)}'}")
  out = []
  for key, runs in by_key.items():
    runs.sort()
    labels = [label for _, label in runs]
    steps, curves = _curves(path, header, rows, labels)
    out.append(Group(key, _run_label(key, algo), np.array([s for s, _ in runs], np.int64),
                     np.array([finals[label] for label in labels], np.float64), steps, curves))
  return out


def _finals_from_eval(path: Path, data: dict) -> dict[str, float]:
  runs = data.get("runs")
  if not isinstance(runs, list) or not runs:
    raise SummaryError(f"{path}: no runs list")
  out = {}
  for r in runs:
    fields = {k: _number(r[k]) for k in ("k", "alpha") if k in r}
    fields["seed"] = str(int(r["seed"]))
    out[",".join(f"{k}={v}" for k, v in fields.items())] = float(r["normalized_score"])
  return out


def _chosen_scores(path: Path, score: str, header, rows,
                   metrics: Path | None = None) -> dict[str, float] | None:
  """Per run label, the score a table asked for instead of the final evaluation:
  ``start`` (start.json: the BC warm start before any adversarial step) or ``last:NAME``
  (metrics.csv's per-run column NAME at its last row that has it)."""
  if score == "final":
    return None
  if score == "start":
    data = _json(path / "start.json")
    return {r["run"]: float(r["normalized_score"]) for r in data.get("runs", [])}
  if score.startswith("last:"):
    name = score[len("last:"):]
    columns = _per_run_columns(header, name)
    if not columns:
      raise SummaryError(f"{metrics or path / 'metrics.csv'}: no per-run column {name}[...]")
    out = {}
    for label, column in columns.items():
      values = [r[column] for r in rows if r[column] not in ("", None)]
      out[label] = float(values[-1]) if values else math.nan
    return out
  raise SummaryError(f"unknown score {score!r}: final, start or last:<metric>")


def _run_facts(path: Path, data: dict, header, rows) -> dict:
  config = _json(path / "config.json") if (path / "config.json").is_file() else {}
  recipe = config.get("recipe") or {}
  ppo = recipe.get("ppo") or {}
  clock = [float(r[CLOCK]) for r in rows if r.get(CLOCK) not in ("", None)]
  return {
      "task": data.get("task"),
      "chunks": data.get("chunks"), "chunks_done": data.get("chunks_done"),
      "steps_per_run": data.get("steps_per_run"), "commit": data.get("commit"),
      "device": data.get("device"), "loop_s": clock[-1] if clock else None,
      "clock": np.array(clock, np.float64),
      "matmul_precision": recipe.get("matmul_precision"),
      "num_envs": ppo.get("num_envs"),
      "staggered_starts": ppo.get("staggered_starts", False),
  }


def load_run_dir(path: Path, label: str, seeds: set[int] | None, score: str) -> Source:
  data = _json(path / "eval.json")
  header, rows = read_metrics(path / "metrics.csv")
  finals = _finals_from_eval(path / "eval.json", data)
  chosen = _chosen_scores(path, score, header, rows)
  if chosen is not None:
    missing = sorted(set(finals) - set(chosen))
    if missing:
      raise SummaryError(f"{path}: no {score} score for runs {missing}")
    finals = {run: chosen[run] for run in finals}
  groups = _groups(path / "metrics.csv", header, rows, finals, data.get("algo"), seeds)
  return Source(path, label, groups, _run_facts(path, data, header, rows))


def load_metrics_file(path: Path, label: str, seeds: set[int] | None,
                      score: str = "final") -> Source:
  header, rows = read_metrics(path)
  columns = _per_run_columns(header, SCORE)
  if not columns:
    raise SummaryError(f"{path}: no {SCORE}[...] columns")
  if score == "start":
    raise SummaryError(f"{path}: score=start needs a run directory's start.json")
  finals = _chosen_scores(path.parent, score, header, rows, path) or {}
  for run, column in columns.items():
    if score == "final":
      values = [r[column] for r in rows if r[column] not in ("", None)]
      finals[run] = float(values[-1]) if values else math.nan
  finals = {run: finals[run] for run in columns if run in finals}
  clock = [float(r[CLOCK]) for r in rows if r.get(CLOCK) not in ("", None)]
  facts = {"loop_s": clock[-1] if clock else None, "clock": np.array(clock, np.float64),
           "steps_per_run": int(float(rows[-1]["env_steps"])) if rows else None}
  return Source(path, label, _groups(path, header, rows, finals, None, seeds), facts)


def load_report_json(path: Path, label: str, seeds: set[int] | None) -> Source:
  """generator_control_report.py's record: per run k, alpha, seed and final score."""
  data = _json(path)
  runs = data.get("runs")
  if not isinstance(runs, list) or not runs or not all("final" in r for r in runs):
    raise SummaryError(f"{path}: not a generator_control_report record (runs with final)")
  by_key: dict[str, list[tuple[int, float]]] = {}
  for r in runs:
    if seeds is None or int(r["seed"]) in seeds:
      key = _key({k: _number(r[k]) for k in ("k", "alpha") if k in r})
      by_key.setdefault(key, []).append((int(r["seed"]), float(r["final"])))
  if not by_key:
    raise SummaryError(f"{path}: no runs with seeds {sorted(seeds or ())}")
  groups = [Group(key, _run_label(key, None), np.array([s for s, _ in sorted(v)], np.int64),
                  np.array([f for _, f in sorted(v)], np.float64), np.zeros(0, np.int64),
                  np.zeros((len(v), 0))) for key, v in by_key.items()]
  facts = {"steps_per_run": data.get("steps_per_run"), "commit": data.get("commit"),
           "run_s": data.get("wall_s"), "device": data.get("device")}
  return Source(path, label, groups, facts)


def load_task_dir(path: Path, label: str, seeds: set[int] | None,
                  program: str | None = None) -> Source:
  try:
    task = results_tree.load_task(path)
  except (ValueError, FileNotFoundError) as e:
    raise SummaryError(str(e).splitlines()[0]) from None
  groups, programs, done = [], set(), []
  for name, m in task.methods.items():
    keep = np.array([seeds is None or int(s) in seeds for s in m.seeds])
    if not keep.any() or (program is not None and m.program != program):
      continue
    programs.add(m.program)
    done.append(m.chunks_done)
    steps = np.zeros(0, np.int64)
    curves = np.zeros((int(keep.sum()), 0))
    if m.curves is not None:
      rows = [(int(s), st, norm) for s, (st, _, norm) in
              zip(np.unique(m.curves.seed), seed_curves(m.curves, task.reference))]
      steps = np.array(sorted(set.intersection(*(set(st.tolist()) for _, st, _ in rows))),
                       np.int64)
      by_seed = {s: dict(zip(st.tolist(), n.tolist())) for s, st, n in rows}
      curves = np.array([[by_seed[int(s)][int(t)] for t in steps] for s in m.seeds[keep]])
    groups.append(Group(name, m.label, m.seeds[keep],
                        results_tree.normalize(task.reference, m.returns[keep]), steps,
                        curves.reshape(int(keep.sum()), len(steps))))
  if not groups:
    raise SummaryError(f"{path}: no runs" + (f" of program {program}" if program else "")
                       + (f" with seeds {sorted(seeds)}" if seeds is not None else ""))
  return Source(path, label, groups, _tree_facts(task.run, programs, groups, done))


def _tree_facts(run: dict | None, programs: set, groups: list[Group],
                done: list | None = None) -> dict:
  """The program's facts from run.json, where the groups come from one program (pick one
  with a source's ``program=``): chunks asked and done (the rows' eval.json
  ``chunks_done``; where not recorded, the evaluations: BC and DAgger evaluate after a few
  chunks only, ``--eval-points``), steps per run, its training
  wall time (``train_wall_s``: compilation, chunks, evaluations) and its run's
  (``run_wall_s``: the runner call around it)."""
  record = ((run or {}).get("programs") or {}).get(next(iter(programs))) if len(
      programs) == 1 else None
  if not record:
    return {}
  return {"chunks": (record.get("config") or {}).get("chunks"),
          "chunks_done": (max(done) if done and None not in done
                          else max(len(g.steps) for g in groups)),
          "device": record.get("device") or (run or {}).get("device"),
          "commit": record.get("commit") or (run or {}).get("commit"),
          "steps_per_run": record.get("steps_per_run"),
          "train_s": record.get("train_wall_s"), "run_s": record.get("run_wall_s")}


def load(path: Path, label: str | None = None, seeds: set[int] | None = None,
         score: str = "final", program: str | None = None) -> Source:
  """The source at ``path`` (a run directory, a results-tree task directory or a metrics
  CSV), its groups cut to ``seeds`` (and, in a results tree, to ``program``'s) and scored
  by ``score`` (run directories only)."""
  label = label or path.name
  if program is not None and not (path / "reference.json").is_file():
    raise SummaryError(f"{path}: program= picks a results tree's program; this is not one")
  if path.is_file() and path.suffix == ".csv":
    return load_metrics_file(path, label, seeds, score)
  if path.is_file() and path.suffix == ".json":
    if score != "final":
      raise SummaryError(f"{path}: a report record has only final scores, not {score!r}")
    return load_report_json(path, label, seeds)
  if (path / "eval.json").is_file():
    return load_run_dir(path, label, seeds, score)
  if (path / "reference.json").is_file():
    if score != "final":
      raise SummaryError(f"{path}: a results tree has only final scores, not {score!r}")
    return load_task_dir(path, label, seeds, program)
  raise SummaryError(f"{path}: not a run directory (eval.json), a results-tree task "
                     "(reference.json), a metrics.csv or a report's .json")
