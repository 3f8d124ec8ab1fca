"""BC and DAgger per task: wall time and normalised score over seeds, one table.

Each task runs ``paper.reproduce`` with ``--methods bc dagger`` (so the budgets, the
policy network and the evaluation are exactly those of Table 1), into a scratch results
tree under ``runs/bench_bc_dagger/``; the table takes the seeds' final evaluations from it.

  python benchmarks/bc_dagger.py                                    # GPU: the five tasks
  python benchmarks/bc_dagger.py --tasks pointmass --seeds 2 --bc-steps 200 \
      --dagger-steps 4000 --eval-episodes 4 --no-save                # CPU smoke
  python benchmarks/bc_dagger.py --from-results results/table1/halfcheetah_old_expert \
      --tasks halfcheetah --no-save                                  # a committed tree's rows

With ``--from-results``, nothing is trained: the table takes the bc and dagger rows of an
existing Table 1 tree (``experiments/reproduce.py``'s ``<results>/<task>/``), the same
runs that Table 1 reports, with the device each ran on. Run it on that device, so the
saved file's name and header name the device that made the numbers.
"""

from __future__ import annotations

import dataclasses
import datetime
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import tyro

import common

from cgail_jax import checkpoint, envs
from cgail_jax.host import cli
from paper import reproduce

@dataclasses.dataclass
class Args:
  tasks: tuple[str, ...] = envs.PAPER_TASKS
  seeds: int = 5
  bc_steps: int | None = None
  """BC gradient steps per run (None: the runner's, as in Table 1)."""
  dagger_steps: int | None = None
  """DAgger env steps per run (None: the runner's)."""
  eval_episodes: int = reproduce.Args.eval_episodes
  scratch: Path = Path("runs/bench_bc_dagger")
  """Where the per-task results and run directories go (replaced on each run)."""
  from_results: Path | None = None
  """Read the bc and dagger rows of this Table 1 tree instead of training (see above)."""
  save: bool = True


def row(task: str, name: str, data: dict, run: dict) -> list[str]:
  scores = np.asarray(data["normalized_scores"])
  returns = np.asarray(data["returns"])
  program = run["programs"][data["program"]]
  return [task, data["label"], program_device(run, program),
          f"{data['steps_per_run']:,} {data['steps_unit']}",
          f"{returns.mean():.0f} ± {returns.std():.0f}",
          f"{scores.mean():.2f} ± {scores.std():.2f}",
          f"{program['run_wall_s']:.0f}", f"{program['train_wall_s']:.0f}"]


def program_device(run: dict, program: dict) -> str:
  """The device of ``program`` (an entry of ``run``'s programs): its own in a tree merged
  from several runs (experiments/merge_results.py), else the run's."""
  return program.get("device") or run["device"]


def made_on_of(data: dict) -> tuple[str, str, int]:
  """(date, device kind, device count) of the Table 1 runs read: the latest date, and the
  kinds joined by '+' when the programs ran on different cards."""
  kinds, counts, dates = set(), set(), set()
  for task in data.values():
    run = task["run"]
    for method in task["methods"].values():
      program = run["programs"][method["program"]]
      device = program_device(run, program)  # "1x NVIDIA H100 80GB HBM3 (gpu)"
      count, _, rest = device.partition("x ")
      kinds.add(rest.rsplit(" (", 1)[0])
      counts.add(int(count))
      date = program.get("date") or run.get("date")
      if date:
        dates.add(date)
  date = max(dates) if dates else datetime.date.today().isoformat()  # trees made before
  return date, "+".join(sorted(kinds)), max(counts)                   # run.json had dates


def main(args: Args) -> None:
  for task in args.tasks:  # every name checked before anything runs
    envs.task_spec(task)
  if args.seeds < 1:
    raise ValueError("--seeds must be >= 1")
  rows, data = [], {}
  if args.from_results is not None:
    for task in args.tasks:  # every file checked before anything is written
      for name in ("run.json", "bc/eval.json", "dagger/eval.json"):
        path = args.from_results / task / name
        if not path.is_file():
          raise FileNotFoundError(f"{path}: not found (make it with experiments/reproduce.py "
                                  f"--env {task}, or drop {task} from --tasks)")
  for task in args.tasks:
    if args.from_results is not None:
      task_dir = args.from_results / task
      record = {"source": str(task_dir)}
    else:
      base = args.scratch / task
      if base.exists():
        shutil.rmtree(base)
      t0 = time.perf_counter()
      task_dir = reproduce.reproduce(reproduce.Args(
          env=task, seeds=args.seeds, bc_steps=args.bc_steps, dagger_steps=args.dagger_steps,
          eval_episodes=args.eval_episodes, methods=("bc", "dagger"),
          results=base / "results", runs_dir=base / "runs"))
      record = {"wall_s": time.perf_counter() - t0}
    run = checkpoint.read_json(task_dir / "run.json")
    data[task] = {**record, "run": run, "methods": {}}
    for name in ("bc", "dagger"):
      method = checkpoint.read_json(task_dir / name / "eval.json")
      data[task]["methods"][name] = method
      rows.append(row(task, name, method, run))
  table = common.markdown_table(
      ["task", "method", "device", "budget per run", "return (seeds)", "normalised (seeds)",
       "wall s (program)", "wall s (training)"], rows)
  table += (f"\n\n{args.seeds} seeds vmapped in one program per method; normalised = "
            "(return - random) / (expert - random) from the demo sidecar; mean ± std over "
            "seeds. Program wall time includes demo loading, the expert, compilation and "
            "the evaluations.")
  print(table)
  if args.save:
    made_on = made_on_of(data) if args.from_results is not None else None
    path = common.save_results("bc_dagger", "BC and DAgger per task", table + "\n", data,
                               "python " + " ".join(sys.argv), made_on)
    print(f"saved {path}")


if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: main(tyro.cli(Args, description=__doc__))))
