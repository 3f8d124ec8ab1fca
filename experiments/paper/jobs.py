"""Table 1's job ledger: one folder per device command that ran Table 1's programs,
``<results>/jobs/<name>/``, holding what ``experiments/paper/table1_job.sh`` returned (its
``job.txt`` and the trees ``r_<task>_<methods>/<task>/``, kept whole, the programs a time
limit cut included). The task trees ``<results>/<task>/`` are merged from these trees, and
the GPU time of Table 1 is the ledger's, every job counted once at its wall time, whatever
share of its programs the table kept.

    python experiments/paper/jobs.py results/table1     # one line per job, then the sum
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path
from typing import NamedTuple

JOBS_DIR = "jobs"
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


def main(results: Path) -> float:
  jobs = ledger(results)
  for j in jobs:
    tasks = sorted({t.name for t in j.trees})
    print(f"{j.name}: {j.card}, {j.seconds:.0f} s, {', '.join(tasks)} ({j.job_id})")
  total = sum(j.seconds for j in jobs)
  print(f"{len(jobs)} jobs, {total:,.0f} s ({total / 60:.1f} min) of GPU")
  return total


if __name__ == "__main__":
  main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("results/table1"))
