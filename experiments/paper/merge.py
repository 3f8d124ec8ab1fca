"""Merging programs of one task's results trees: for a task whose methods do not all fit
one device command, each program runs in its own and is moved into one tree, keeping its
own provenance."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Sequence

from cgail_jax import checkpoint
from paper.task_tree import REFERENCE_KEYS, metrics_name

PROVENANCE_KEYS = ("device", "date", "commit", "command")


def merge_programs(into: Path, source: Path, programs: Sequence[str],
                   force: bool = False) -> dict:
  """Moves whole programs of one task's tree ``source`` into the same task's tree ``into``.

  For a task whose every method does not fit one device command: the methods of each
  named program (its run.json entry's ``methods``) are copied from ``source``, and its
  run.json entry goes into ``into``'s with the source run's device, date, commit and
  command, so each program keeps its own provenance; ``into``'s run.json gets a
  ``sources`` list (one entry per run the tree now draws on, with its ``args``, its
  ``wall_s`` and its ``device_s``: the seconds of the programs the tree keeps from it,
  their ``run_wall_s``) in place of its own ``args``. The reference rows must agree, and
  ``source`` must be one run's tree (not itself merged). Without ``force`` a program
  ``into`` already holds is refused; with it, that program's method directories are
  replaced. Returns the new run.json.
  """
  into, source = Path(into), Path(source)

  def read_run(tree):
    path = tree / "run.json"
    if not path.is_file():
      raise FileNotFoundError(f"{path}: no run.json (not a tree experiments/reproduce.py wrote)")
    return checkpoint.read_json(path)

  mine, theirs = read_run(into), read_run(source)
  if "sources" in theirs:
    raise ValueError(f"{source}/run.json: a merged tree; take programs from the runs' own "
                     "trees")
  if mine.get("task") != theirs.get("task"):
    raise ValueError(f"{source}: task {theirs.get('task')!r}, but {into} is "
                     f"{mine.get('task')!r}")
  ref_a, ref_b = (checkpoint.read_json(t / "reference.json") for t in (into, source))
  if any(ref_a.get(k) != ref_b.get(k) for k in REFERENCE_KEYS):
    raise ValueError(f"{source}/reference.json: random/expert returns differ from "
                     f"{into}'s (other demos): the scores would not compare")
  if not programs or len(set(programs)) != len(programs):
    raise ValueError("name one or more distinct programs to take")
  for name in programs:
    if name not in theirs.get("programs", {}):
      raise ValueError(f"{source}/run.json: no program {name!r} (it has "
                       f"{', '.join(theirs.get('programs', {})) or 'none'})")
    if name in mine.get("programs", {}) and not force:
      raise FileExistsError(f"{into}: already holds program {name!r} (pass --force to "
                            "replace it)")
  for name in programs:
    for method in theirs["programs"][name]["methods"]:
      if not (source / method / "eval.json").is_file():
        raise FileNotFoundError(f"{source / method}/eval.json: missing")

  def provenance(run):
    return {k: run.get(k) for k in PROVENANCE_KEYS}

  sources = mine.get("sources") or [dict(provenance(mine), args=mine.get("args"),
                                         programs=list(mine["programs"]),
                                         complete=bool(mine.get("complete", True)),
                                         wall_s=mine.get("wall_s"), job=mine.get("job"))]
  merged = {k: v for k, v in mine.items() if k != "args"}  # each source keeps its own
  merged["programs"] = {}
  for name, entry in mine["programs"].items():  # stamp the programs that stay
    if name not in programs:
      merged["programs"][name] = {**provenance(mine), **entry}
  staging = into.parent / f".{into.name}.merging"
  if staging.exists():
    shutil.rmtree(staging)
  shutil.copytree(into, staging)
  for name in programs:
    for method in mine.get("programs", {}).get(name, {}).get("methods", []):
      shutil.rmtree(staging / method, ignore_errors=True)
    for method in theirs["programs"][name]["methods"]:
      shutil.copytree(source / method, staging / method)
    (staging / metrics_name(name)).unlink(missing_ok=True)
    if (source / metrics_name(name)).is_file():  # trees written before it lack it
      shutil.copyfile(source / metrics_name(name), staging / metrics_name(name))
    merged["programs"][name] = {**provenance(theirs), **theirs["programs"][name]}
  for s in sources:
    s["programs"] = [p for p in s["programs"] if p not in programs]
  sources = [s for s in sources if s["programs"]]
  sources.append(dict(provenance(theirs), args=theirs.get("args"), programs=list(programs),
                      complete=bool(theirs.get("complete", True)), wall_s=theirs.get("wall_s"),
                      job=theirs.get("job")))
  for s in sources:  # each job's device seconds, of the programs the tree keeps from it
    s["device_s"] = round(sum(merged["programs"][p]["run_wall_s"] for p in s["programs"]), 1)
  merged["sources"] = sources
  merged["complete"] = bool(mine.get("complete", True)) and bool(theirs.get("complete", True))
  merged["wall_s"] = None  # several runs: each program's run_wall_s stands
  merged["device_s"] = round(sum(p["run_wall_s"] for p in merged["programs"].values()), 1)
  for key in PROVENANCE_KEYS:
    merged[key] = "; ".join(sorted({str(s[key]) for s in sources}))
  (staging / "run.json").write_text(json.dumps(merged, indent=2) + "\n")
  shutil.rmtree(into)
  shutil.move(str(staging), str(into))
  return merged
