"""Table 1's job ledger: one folder per device command that ran Table 1's programs,
``<results>/jobs/<name>/``, holding what ``experiments/paper/table1_job.sh`` returned (its
``job.txt`` and the trees ``r_<task>_<methods>/<task>/``, kept whole, the programs a time
limit cut included). The task trees ``<results>/<task>/`` are merged from these trees, and
the GPU time of Table 1 is the ledger's, every job counted once at its wall time, whatever
share of its programs the table kept.

``assemble`` writes a task's tree from the ledger: for each of the paper's programs the one
tree that ran it to its last chunk, merged (``paper.merge``). ``experiments/table1_jobs.py``
is the command line.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from typing import NamedTuple

from paper.merge import merge_programs

JOBS_DIR = "jobs"
PAPER_PROGRAMS = ("cgail", "airl", "bc", "dagger")  # reproduce.py's, the warm one left out
_EXIT = re.compile(r"^\S+: (?:done|failed) at (\d+) s\b", re.M)  # reproduce_programs.sh's
_CARD = re.compile(r"^GPU 0: (.+?) \(UUID", re.M)  # nvidia-smi -L


class Job(NamedTuple):
  name: str          # its folder under <results>/jobs
  card: str          # nvidia-smi's name of the card, e.g. "NVIDIA H100 80GB HBM3"
  seconds: float     # the last process's exit, seconds from the job's start
  job_id: str        # the CGAIL_JOB its trees' run.json record
  trees: tuple[Path, ...]  # r_<task>_<methods>/<task>/


def read_job(folder: Path) -> Job:
  """One ledger entry; raises ValueError naming the file when its job.txt has no card or no
  process exit, or its trees disagree on the job they ran in."""
  text = (folder / "job.txt").read_text()
  exits, card = _EXIT.findall(text), _CARD.search(text)
  if not exits or card is None:
    raise ValueError(f"{folder / 'job.txt'}: no {'process exit' if not exits else 'GPU'} "
                     "line (not table1_job.sh's)")
  trees = tuple(sorted(p.parent for p in folder.glob("r_*/*/run.json")))
  ids = {json.loads((t / "run.json").read_text()).get("job") for t in trees}
  if len(ids) != 1 or None in ids:
    raise ValueError(f"{folder}: its trees record jobs {sorted(map(str, ids))}, not one")
  return Job(folder.name, card.group(1), float(max(map(int, exits))), ids.pop(), trees)


def ledger(results: Path) -> list[Job]:
  """Every job under ``results/jobs``, by name (empty if there is none)."""
  root = Path(results) / JOBS_DIR
  return [read_job(d) for d in sorted(root.iterdir()) if d.is_dir()] if root.is_dir() else []


def program_status(tree: Path) -> tuple[list[str], list[str]]:
  """(the programs of one tree, its run.json's, whose every method ran its last chunk; the
  others)."""
  run = json.loads((tree / "run.json").read_text())
  finished, short = [], []
  for name, entry in run.get("programs", {}).items():
    evals = [json.loads((tree / m / "eval.json").read_text()) for m in entry["methods"]]
    done = evals and all(e["chunks_done"] == e["chunks"] for e in evals)
    (finished if done else short).append(name)
  return finished, short


def assemble(results: Path, task: str, force: bool = False) -> Path:
  """Writes ``results/<task>/`` from the ledger: each of ``PAPER_PROGRAMS`` from the one
  ledger tree that finished it, the trees merged, each program keeping its job. Raises
  ValueError if a program has no such tree or two, or a tree it takes holds a program it
  does not finish; FileExistsError if the tree exists and ``force`` is off."""
  results, taken = Path(results), {}
  for job in ledger(results):
    for tree in job.trees:
      if tree.name != task:
        continue
      finished, short = program_status(tree)
      for name in finished:
        if name in taken:
          raise ValueError(f"{task}: {name} finished in both {taken[name]} and {tree}")
        if name in PAPER_PROGRAMS:
          taken[name] = tree
      if finished and short:
        raise ValueError(f"{tree}: holds {', '.join(sorted(short))} short of its last chunk beside "
                         "finished programs; it cannot be merged whole")
  missing = [p for p in PAPER_PROGRAMS if p not in taken]
  if missing:
    raise ValueError(f"{task}: the ledger has no finished {', '.join(missing)}")
  into = results / task
  if into.exists():
    if not force:
      raise FileExistsError(f"{into}: exists (pass --force to write it again)")
    shutil.rmtree(into)
  trees = sorted(set(taken.values()))
  shutil.copytree(trees[0], into)
  for tree in trees[1:]:
    merge_programs(into, tree, [p for p, t in taken.items() if t == tree])
  return into
