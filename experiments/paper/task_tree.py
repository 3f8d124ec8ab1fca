"""One task's results tree, written from its programs' run directories: reference.json,
each method's eval.json and curves.csv, each program's metrics.csv, and run.json (the
provenance); ``--collect`` reads runs that another command finished (``collected_run``)."""

from __future__ import annotations

import csv
import dataclasses
import datetime
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np

from cgail_jax import checkpoint
from cgail_jax.data import demos, scores
from cgail_jax.host import cli, records, rundir
from cgail_jax.host.config import RunConfig
from cgail_jax.host.settings import resolve
from paper import results_tree, task_data
from paper.programs import Args, Method, Program, as_command, runs_dir

REFERENCE_KEYS = ("random_return_mean", "random_return_std", "expert_return_mean",
                  "expert_return_std")
DEVICE_S_NOTE = ("device_s is the summed wall time of the runs (each runner.run call: demo "
                 "loading, compilation, training chunks, evaluations, checkpoints), i.e. wall "
                 "time on the device, since JAX gives no separate device clock; wall_s adds "
                 "the checks and the writing of this tree")
COLLECTED_NOTE = ("collected: device_s is the summed training wall time of the runs over all "
                  "their sessions (the last time/wall_s of each metrics.csv, made cumulative: "
                  "chunks, compilation, evaluations, checkpoints; not the set-up before each "
                  "host loop), and so is wall_s; collect_wall_s is the collection's own")
# config.json args a collected run must share with its program (its other settings stand);
# recipe and init_from_bc tell the warm-started program's run from the scratch one's.
COLLECT_KEYS = ("env", "algo", "k", "seeds", "seed", "recipe", "init_from_bc")
HASH_KEYS = results_tree.HASH_KEYS  # what a task's rows must share: code, its data, recipe
RUN_HASH_KEYS = ("code_hash", "data_hash", "recipe_hash")  # what a run records (provenance)
NO_HASHES = "not recorded: the run predates the hashes"


def reference(task: str) -> dict:
  """Random and expert return mean and std from the task's demo sidecar."""
  meta = demos.read_meta(task)
  scores.reference_returns(meta)  # present, finite and distinct means
  missing = [k for k in REFERENCE_KEYS if k not in meta]
  if missing:
    raise ValueError(f"{task}: demo sidecar lacks {missing}; remake it with "
                     "experiments/make_demos.py")
  return {k: float(meta[k]) for k in REFERENCE_KEYS}


def collected_run(p: Program) -> tuple[RunConfig, dict, float]:
  """--collect: the (config, eval.json, training wall seconds over all sessions) of program
  ``p``'s run directory; raises with one line unless it is ``p``'s run, evaluated after its
  last checkpoint."""
  out = p.config.out
  drop = " ".join(dict.fromkeys(m.method for m in p.methods))
  for path in (out, out / rundir.CONFIG, out / "eval.json"):
    if not path.exists():
      raise FileNotFoundError(f"{path}: not found; --collect needs the {p.name} program's run "
                              f"(run it first, or drop {drop} from --methods)")
  run = rundir.RunDir(out)
  recorded = records.migrate(run.config)  # written by older code, read in today's terms
  seen = recorded["args"]
  want = records.args_record(resolve(p.config))
  wrong = [f"{k} {seen.get(k)!r}, not {want[k]!r}" for k in COLLECT_KEYS
           if seen.get(k) != want[k]]
  if wrong:
    raise ValueError(f"{out}/{rundir.CONFIG}: not the {p.name} program's run: {'; '.join(wrong)} "
                     "(pass the --methods and --seeds it ran with, or another --runs-dir)")
  evaluated = checkpoint.read_json(out / "eval.json")
  latest = run.latest_checkpoint()
  done = evaluated.get("chunks_done")
  if latest is None and isinstance(done, int) and done >= 1 and done == evaluated.get("chunks"):
    # a copy of a finished run kept without its checkpoints (results/from_scratch/<task>): its
    # eval.json is of its last chunk, as no chunk came after
    latest = (done, None)
  if latest is None:
    raise ValueError(f"{out}: no checkpoint: the run stopped before its first chunk ended; "
                     f"run the {p.name} program again (without --collect)")
  chunk, _ = latest
  if not isinstance(done, int) or done < chunk:
    raise ValueError(f"{out}: eval.json is older than the last checkpoint (chunk {chunk}): the "
                     "run was stopped mid-chunk; finish it with experiments/run.py --resume "
                     f"{out}")
  if done != chunk:
    raise ValueError(f"{out}: eval.json is of chunk {done}, past the last checkpoint (chunk "
                     f"{chunk}): not this run's evaluation")
  wall = rundir.cumulative_wall(rundir.read_metrics(out).get("time/wall_s", []))
  return records.flags_from(recorded), evaluated, (wall[-1] if wall else 0.0)


def _label(k: float, seed: int) -> str:
  return f"k={k:g},seed={seed}"


def row_hashes(first: dict, last: dict, task: str | None = None) -> dict:
  """A row's hashes from its run's config.json (``first``, the first session's) and
  eval.json (``last``): each of ``RUN_HASH_KEYS`` where both sessions recorded the same,
  else None with its reason in ``hash_notes`` (never a made-up hash); then, for ``task``,
  ``task_data_hash``, the hash of that task's own files in the data tree the run recorded
  (``task_data``), which ``results_tree.accept`` compares in place of ``data_hash``."""
  a, b = first.get("hashes") or {}, last.get("hashes") or {}
  out, notes = {}, {}
  for key in RUN_HASH_KEYS:
    out[key] = b.get(key) if a.get(key) == b.get(key) else None
    if b.get(key) is None:
      notes[key] = (b.get("hash_notes") or {}).get(key, NO_HASHES)
    elif a.get(key) != b.get(key):
      notes[key] = (f"the run was resumed under another one: first session "
                    f"{a.get(key)}, last {b.get(key)}")
  if task is not None:
    out["task_data_hash"], note = (task_data.task_data_hash(task, out["data_hash"])
                                   if out["data_hash"] else (None, notes["data_hash"]))
    if note:
      notes["task_data_hash"] = note
  return {**out, "hash_notes": notes}


def method_eval(m: Method, program: Program, run_eval: dict,
                wall_s: float | None = None, first: dict | None = None) -> dict:
  """The results eval.json of method ``m`` from its program's run eval.json (and its
  config.json, ``first``, for ``row_hashes``); ``wall_s`` is the run's training wall time
  (None: its last session's, all of a run reproduce made)."""
  rows = sorted((r for r in run_eval["runs"] if r["k"] == m.k), key=lambda r: r["seed"])
  if not rows:
    raise ValueError(f"{program.config.out}/eval.json: no runs with k={m.k:g}")
  bc = program.config.algo == "bc"
  return {
      "method": m.method,
      "k": m.k if m.method in ("cgail", "gail", "airl", *results_tree.WARM_METHODS) else None,
      "label": m.label, "seeds": [r["seed"] for r in rows],
      "returns": [r["return_mean"] for r in rows],
      "return_stds": [r["return_std"] for r in rows],
      "normalized_scores": [r["normalized_score"] for r in rows],
      "steps_per_run": run_eval["steps_per_run"],
      "steps_unit": "gradient steps" if bc else "env steps",
      "eval_episodes": run_eval["eval_episodes"],
      "chunks_done": run_eval.get("chunks_done"), "chunks": run_eval.get("chunks"),
      "wall_s": run_eval["wall_s_this_session"] if wall_s is None else wall_s,
      "program": program.name, "algo": program.config.algo,
      "run_dir": str(program.config.out), "commit": run_eval.get("commit"),
      **row_hashes(first or {}, run_eval, program.config.env)}


def method_curves(m: Method, run_dir: Path, seeds: list[int]) -> list[tuple]:
  """(seed, env_steps, wall_s, return) rows from the run's metrics.csv; for BC env_steps
  counts gradient steps, the x axis of its metrics. wall_s is summed over the run's sessions
  (``rundir.cumulative_wall``). A step logged twice (a session killed between a chunk's row
  and its checkpoint, the chunk run again on resume) keeps its last row; a chunk not
  evaluated (``--eval-points``: its cells blank) has none."""
  with open(run_dir / "metrics.csv", newline="") as f:
    table = list(csv.DictReader(f))
  walls = rundir.cumulative_wall([float(row["time/wall_s"]) for row in table])
  last = {int(float(row["env_steps"])): (row, wall) for row, wall in zip(table, walls)}
  return [(s, step, wall, float(row[f"eval/return[{_label(m.k, s)}]"]))
          for s in seeds for step, (row, wall) in last.items()
          if row[f"eval/return[{_label(m.k, s)}]"] not in ("", None)]


def write_method(task_dir: Path, m: Method, program: Program, run_eval: dict,
                 wall_s: float | None = None, first: dict | None = None) -> dict:
  data = method_eval(m, program, run_eval, wall_s, first)
  d = task_dir / m.name
  d.mkdir(parents=True)
  (d / "eval.json").write_text(json.dumps(data, indent=2) + "\n")
  with open(d / "curves.csv", "w", newline="") as f:
    writer = csv.writer(f)
    writer.writerow(results_tree.CURVE_COLUMNS)
    writer.writerows(method_curves(m, program.config.out, data["seeds"]))
  return data


def _record(obj) -> dict:
  return {k: (str(v) if isinstance(v, Path) else list(v) if isinstance(v, tuple) else v)
          for k, v in dataclasses.asdict(obj).items()}


def write_tree(args: Args, ref: dict, done: list[Program], run_evals: dict, timing: dict,
               used: dict, started: float, command: str | None, complete: bool):
  """Writes ``<results>/<env>/`` for the programs ``done`` (staged, then moved into place,
  replacing the tree; ``check`` allowed that); returns (task_dir, written, run).

  ``timing`` holds each program's seconds: its runner.run call's, or with ``args.collect``
  its run's training time over all sessions, which is then every wall time written."""
  task_dir = args.results / args.env
  staging = runs_dir(args) / "_results"
  if staging.exists():
    shutil.rmtree(staging)
  staging.mkdir(parents=True)
  (staging / "reference.json").write_text(json.dumps(
      {**ref, "source": str(demos.sidecar_path(demos.demo_path(args.env)))}, indent=2) + "\n")
  train_wall = {p.name: timing[p.name] if args.collect else
                run_evals[p.name]["wall_s_this_session"] for p in done}
  firsts = {p.name: rundir.RunDir(p.config.out).config for p in done}
  written = {m.name: write_method(staging, m, p, run_evals[p.name], train_wall[p.name],
                                  firsts[p.name]) for p in done for m in p.methods}
  for p in done:  # every training scalar, per run where the runner keeps it so
    shutil.copyfile(p.config.out / "metrics.csv", staging / metrics_name(p.name))
  sessions = {}  # the run's first session (config.json) and last (eval.json)
  settings = {p.name: resolve(used[p.name]) for p in done}
  for p in done:
    first, last = firsts[p.name], run_evals[p.name]
    sessions[p.name] = {
        "run_commits": {"first_session": first.get("commit"),
                        "last_session": last.get("commit")},
        "run_devices": {"first_session": first.get("device"),
                        "last_session": last.get("device")},
        "run_hashes": {"first_session": first.get("hashes"),
                       "last_session": last.get("hashes")},
        "solver": first.get("solver")}  # absent from the oldest run dirs
  here = {"device": cli.device_description(), "date": datetime.date.today().isoformat(),
          "commit": cli.git_commit()}
  device_s = round(sum(timing.values()), 1)
  run = {
      "task": args.env, **here, "command": command or as_command(args), "args": _record(args),
      # processes side by side on one card share a job (reproduce_programs.sh sets it), so
      # the report counts their device time once
      "job": os.environ.get("CGAIL_JOB") or None,
      "complete": complete, "collected": args.collect,
      "wall_s": device_s if args.collect else round(time.time() - started, 1),
      "device_s": device_s, "device_s_note": COLLECTED_NOTE if args.collect else DEVICE_S_NOTE,
      "programs": {p.name: {
          "methods": [m.name for m in p.methods], "config": records.args_record(settings[p.name]),
          "fixed_horizon": settings[p.name].fixed_horizon,
          "normalize_reward": settings[p.name].normalize_reward,
          "run_dir": str(p.config.out), "run_wall_s": round(timing[p.name], 1),
          "train_wall_s": train_wall[p.name],
          "steps_per_run": run_evals[p.name]["steps_per_run"], **sessions[p.name]}
          for p in done}}
  if args.collect:  # the runs' provenance; this collection's apart
    for key, field in (("device", "run_devices"), ("commit", "run_commits")):
      run[key] = "; ".join(sorted({v for s in sessions.values() for v in s[field].values()
                                   if v}))
    run["collected_by"] = here
    run["collect_wall_s"] = round(time.time() - started, 1)
  (staging / "run.json").write_text(json.dumps(run, indent=2) + "\n")
  if task_dir.exists():
    shutil.rmtree(task_dir)
  task_dir.parent.mkdir(parents=True, exist_ok=True)
  shutil.move(str(staging), str(task_dir))
  return task_dir, written, run


def metrics_name(program: str) -> str:
  """The file of a task's tree that holds a program's run's metrics.csv, e.g. cgail-metrics.csv."""
  return f"{program}-metrics.csv"


def summary(task: str, ref: dict, written: dict[str, dict], run: dict) -> str:
  """A short plain-text table: raw return over seeds, normalised mean, budget, wall time."""
  span = ref["expert_return_mean"] - ref["random_return_mean"]
  rows = [("Random", f"{ref['random_return_mean']:.0f} ± {ref['random_return_std']:.0f}",
           "0.00", "", ""),
          ("Expert", f"{ref['expert_return_mean']:.0f} ± {ref['expert_return_std']:.0f}",
           "1.00", "", "")]
  for data in written.values():
    r = np.asarray(data["returns"])
    rows.append((data["label"], f"{r.mean():.0f} ± {r.std():.0f}",
                 f"{(r.mean() - ref['random_return_mean']) / span:.2f}",
                 f"{data['steps_per_run']:,} {data['steps_unit'].split()[0]}",
                 f"{data['wall_s']:.0f}"))
  header = ("method", "return (seeds)", "normalised", "steps per run", "wall s")
  widths = [max(len(r[i]) for r in (header, *rows)) for i in range(len(header))]
  lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in (header, *rows)]
  return "\n".join([f"{task}: {run['device']}, wall {run['wall_s']:.0f} s, device "
                    f"{run['device_s']:.0f} s", *lines])

