"""The mission's command timed from outside the process, at a base commit and at HEAD, one
after the other (issue 73): set-up, compile, chunk 2, the steady chunk, the evaluation share,
the final score and the process wall of each arm.

  # here, where .git is: the base's files (the GPU machine gets the working tree, no .git)
  rm -rf .base73 && mkdir .base73 && git archive 2f3ccd9 -- cgail_jax experiments \\
      pyproject.toml | tar -x -C .base73      # data/ is HEAD's (git diff 2f3ccd9 HEAD -- data)
  # on the GPU: run.py --env ant --k 10 at the base, at HEAD with an empty cache, again warm
  python benchmarks/headline_wall.py --base-dir .base73
  # one 20-run program, each arm its own invocation (~550 s each), then one table of both
  python benchmarks/headline_wall.py --base-dir .base73 --env walker2d --k 0,0.1,1,10 \\
      --seeds 5 --arms base --cache-dir .cache73
  python benchmarks/headline_wall.py --base-dir .base73 --env walker2d --k 0,0.1,1,10 \\
      --seeds 5 --arms cold --cache-dir .cache73
  python benchmarks/headline_wall.py --combine benchmarks/results/headline_wall_walker2d_base-h100.json \\
      benchmarks/results/headline_wall_walker2d_cold-h100.json
  # the whole path on a CPU, tiny
  python benchmarks/headline_wall.py --base-dir .base73 --env pointmass --k 0,1 \\
      --run-args="--chunks 4 --total-steps 2560 --num-envs 16 --eval-episodes 4" --no-save

Arms: ``base`` runs ``<base-dir>/experiments/run.py`` with PYTHONPATH at the base dir (its
data/ a link to HEAD's) and no compilation cache; ``cold`` runs HEAD's with an empty
``--cache-dir`` (emptied first); ``warm`` runs it again on what ``cold`` left there. Each
arm's clock starts when its process is started. Set-up: until the progress bar's first
line (0/N chunks), which the host loop prints just before dispatching chunk 1; chunk walls:
metrics.csv's ``time/wall_s`` differences; compile: chunk 1 less the steady median (chunks
3..N); the evaluation share: HEAD's ``time/eval_s`` over its loop's wall (the base has no
such column). The process itself reports its first chunk's compiling (the "first chunk: X s,
Y s of it compiling" line) and, at HEAD, ``time/setup_s`` and ``time/compile_s``. Each
invocation writes ``<results>/<name>-<card>.{md,json}`` (``common.save_results``; the name
says the arms it ran unless all three: ``headline_wall_ant``, ``headline_wall_walker2d_base``)
and each arm's metrics.csv, eval.json, config.json and log in ``<name>-<card>/<arm>/``;
``--combine`` makes one table (``headline_wall_<env>``) of several invocations' arms.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import json
import os
import re
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import tyro

import common

ROOT = Path(__file__).resolve().parents[1]
ARMS = ("base", "cold", "warm")
BAR = re.compile(r"\|\s*0/\d+ \[")  # tqdm's first line: the loop is about to run chunk 1
FIRST_CHUNK = re.compile(r"first chunk: ([\d.]+) (s|min|h), ([\d.]+) (s|min|h) of it compiling")
UNIT = {"s": 1.0, "min": 60.0, "h": 3600.0}
# The bars: one run (the mission's command) and a 20-run program.
SOLO_BARS = {"cold": 0.8, "warm": 0.55}
GRID_BAR = 0.9


@dataclasses.dataclass
class Args:
  env: str = "ant"
  k: str = "10"
  seeds: int = 1
  arms: tuple[str, ...] = ARMS
  """Which arms this invocation runs, in this order: base, cold, warm."""
  base_dir: Path = Path(".base73")
  """The base commit's cgail_jax/ and experiments/ (``git archive``, the docstring's)."""
  base_commit: str = "2f3ccd9"
  """What the base dir holds (recorded; its run.py reads it as CGAIL_GIT_COMMIT)."""
  cache_dir: Path | None = None
  """HEAD's compilation cache (emptied before ``cold``; default: a temporary one)."""
  run_args: str = ""
  """More run.py flags for every arm, one string after "=": --run-args="--preset smoke"."""
  name: str | None = None
  """Results name (default headline_wall_<env>, and _<arm> for each arm where not all ran)."""
  results: Path = common.RESULTS
  save: bool = True
  combine: tuple[Path, ...] = ()
  """Only write one table of these invocations' .json files (no run)."""


def device_kind() -> tuple[str, int, str]:
  """(device kind, count, jax version) from a child process: this one must not take the
  accelerator's memory from the arms."""
  out = subprocess.run([sys.executable, "-c", "import jax; d = jax.devices(); print(getattr("
                        "d[0], 'device_kind', d[0].platform)); print(len(d)); "
                        "print(jax.__version__)"], capture_output=True, text=True, check=True)
  kind, count, version = out.stdout.strip().splitlines()[-3:]
  return kind, int(count), version


def arm_env(arm: str, args: Args, cache: Path) -> dict:
  env = {k: v for k, v in os.environ.items()
         if k not in ("JAX_COMPILATION_CACHE_DIR", "CGAIL_JAX_CACHE_DIR", "PYTHONPATH")}
  # the path's other entries stay (the GPU machine's packages, installed with --target)
  others = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep)
            if p and Path(p).resolve() not in (ROOT.resolve(), args.base_dir.resolve())]
  if arm == "base":
    return {**env, "PYTHONPATH": os.pathsep.join([str(args.base_dir.resolve()), *others]),
            "CGAIL_GIT_COMMIT": args.base_commit}
  return {**env, "PYTHONPATH": os.pathsep.join([str(ROOT), *others]),
          "CGAIL_JAX_CACHE_DIR": str(cache)}


def check_base(args: Args) -> None:
  """The base dir holds a cgail_jax that its PYTHONPATH imports, and data/ (HEAD's)."""
  if not (args.base_dir / "cgail_jax").is_dir() or not (args.base_dir / "experiments").is_dir():
    raise SystemExit(f"error: {args.base_dir}: no cgail_jax/ and experiments/ (make it as the "
                     "docstring says)")
  data = args.base_dir / "data"
  if data.is_symlink() and data.resolve() != (ROOT / "data").resolve():
    data.unlink()  # made on another machine, where the checkout lay elsewhere
  if not data.exists():
    data.symlink_to(ROOT / "data", target_is_directory=True)
  # -P: no working directory on the path, as for a script run from elsewhere
  found = subprocess.run([sys.executable, "-P", "-c", "import importlib.util as u; print(u."
                          "find_spec('cgail_jax').origin)"], capture_output=True, text=True,
                         check=True, cwd=ROOT, env=arm_env("base", args, Path())).stdout.strip()
  if not Path(found).resolve().is_relative_to(args.base_dir.resolve()):
    raise SystemExit(f"error: the base arm would import {found}, not the base dir's")


def timed_run(command: list[str], env: dict, log: Path) -> dict:
  """Runs ``command``; returns its process wall and when its progress bar first showed,
  both from the start of the process, and the text it printed (written to ``log``)."""
  seen = {"bar": None}
  chunks = []
  start = time.time()
  proc = subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT)

  def read():
    text = ""
    while data := os.read(proc.stdout.fileno(), 65536):
      chunks.append(data)
      if seen["bar"] is None:
        text += data.decode(errors="replace")
        if BAR.search(text):
          seen["bar"] = time.time() - start

  reader = threading.Thread(target=read)
  reader.start()
  code = proc.wait()
  wall = time.time() - start
  reader.join()
  text = b"".join(chunks).decode(errors="replace")
  # a progress bar's redraws kept as their last state, so the log stays readable
  log.write_text("\n".join(line.split("\r")[-1] for line in text.split("\n")))
  if code:
    raise SystemExit(f"error: {shlex.join(command)} exited with {code}; its output: {log}")
  return {"wall_s": wall, "setup_s": seen["bar"], "text": text}


def read_columns(path: Path) -> dict[str, list[float]]:
  with open(path, newline="") as f:
    rows = list(csv.DictReader(f))
  return {k: [float(r[k]) for r in rows if r.get(k) not in ("", None)] for k in rows[0]}


def breakdown(arm: str, out: Path, ran: dict) -> dict:
  """An arm's numbers from its run directory ``out`` and ``timed_run``'s ``ran``."""
  columns = read_columns(out / "metrics.csv")
  wall = columns["time/wall_s"]
  chunk = [b - a for a, b in zip([0.0, *wall], wall)]
  steady = statistics.median(chunk[2:]) if len(chunk) > 2 else None
  first = FIRST_CHUNK.search(ran["text"])
  evaluation = json.loads((out / "eval.json").read_text())
  scores = [r["normalized_score"] for r in evaluation["runs"]]
  row = {"arm": arm, "commit": evaluation.get("commit"), "process_wall_s": ran["wall_s"],
         "setup_s": ran["setup_s"], "chunks": len(chunk), "chunk_1_s": chunk[0],
         "chunk_2_s": chunk[1] if len(chunk) > 1 else None, "steady_median_s": steady,
         "compile_s": chunk[0] - steady if steady is not None else None,
         "first_chunk_compiling_s": (float(first[3]) * UNIT[first[4]]) if first else None,
         "loop_wall_s": wall[-1], "final_score_mean": statistics.fmean(scores),
         "final_scores": scores}
  if "time/eval_s" in columns:  # HEAD's columns
    row.update(eval_share=sum(columns["time/eval_s"]) / wall[-1],
               setup_column_s=columns["time/setup_s"][0],
               compile_column_s=columns["time/compile_s"][0])
  return row


def run_arms(args: Args) -> list[dict]:
  work = Path(tempfile.mkdtemp(prefix="headline_wall-"))
  cache = args.cache_dir or work / "cache"
  if "base" in args.arms:
    check_base(args)
  flags = ["--env", args.env, "--k", args.k, "--seeds", str(args.seeds),
           *shlex.split(args.run_args)]
  rows = []
  try:
    for arm in args.arms:
      if arm == "cold":
        shutil.rmtree(cache, ignore_errors=True)
      script = (args.base_dir if arm == "base" else ROOT) / "experiments" / "run.py"
      out = work / arm
      command = [sys.executable, str(script), *flags, "--out", str(out)]
      print(f"{arm}: {shlex.join(command)}", file=sys.stderr, flush=True)
      ran = timed_run(command, arm_env(arm, args, cache), work / f"{arm}.log")
      shown = ["python", str(script.relative_to(ROOT) if script.is_relative_to(ROOT) else script),
               *flags, "--out", f"TMP/{arm}"]  # as one would type it, from the repository
      rows.append({**breakdown(arm, out, ran), "command": shlex.join(shown)})
      shutil.copy(work / f"{arm}.log", out / "log.txt")
      print(f"{arm}: {rows[-1]['process_wall_s']:.1f} s", file=sys.stderr, flush=True)
    rows[0]["_work"] = str(work)
  except BaseException:
    shutil.rmtree(work, ignore_errors=True)
    raise
  return rows


def _cell(value, digits: int = 1) -> str:
  return "n/a" if value is None else f"{value:.{digits}f}"


def checks(rows: list[dict]) -> list[str]:
  """The issue's bars that these arms can be held to, each with its number."""
  by_arm = {r["arm"]: r for r in rows}
  base = by_arm.get("base")
  solo = all(len(r["final_scores"]) == 1 for r in rows)
  lines = []
  for arm, bar in (SOLO_BARS if solo else {"cold": GRID_BAR}).items():
    if base and arm in by_arm:
      ratio = by_arm[arm]["process_wall_s"] / base["process_wall_s"]
      lines.append(f"{arm} process wall / base's: {ratio:.2f} (bar <= {bar})")
  if base and solo:
    for arm in ("cold", "warm"):
      if arm in by_arm:
        lines.append(f"{arm} final score - base's: "
                     f"{by_arm[arm]['final_score_mean'] - base['final_score_mean']:+.4f} "
                     "(bar: 0, same seed and card)")
  for r in rows:
    if r["arm"] == "base":
      continue
    if r["steady_median_s"]:
      lines.append(f"{r['arm']} chunk 2 / steady median: "
                   f"{r['chunk_2_s'] / r['steady_median_s']:.2f} (bar <= 1.25)")
    lines.append(f"{r['arm']} set-up: {_cell(r['setup_s'])} s (bar <= 10)")
  if "warm" in by_arm:
    lines.append(f"warm compile: {_cell(by_arm['warm']['compile_s'])} s (bar <= 10)")
  return lines


def table(rows: list[dict]) -> str:
  base = next((r["process_wall_s"] for r in rows if r["arm"] == "base"), None)
  headers = ["arm", "commit", "process wall s", "/ base", "set-up s", "compile s", "chunk 1 s",
             "chunk 2 s", "steady median s", "eval share", "final score", "compiling (its line) s",
             "set-up, compile (its columns) s"]
  body = [[r["arm"], (r["commit"] or "?")[:7], _cell(r["process_wall_s"]),
           _cell(r["process_wall_s"] / base, 2) if base else "n/a", _cell(r["setup_s"]),
           _cell(r["compile_s"]), _cell(r["chunk_1_s"]), _cell(r["chunk_2_s"]),
           _cell(r["steady_median_s"]), _cell(r.get("eval_share"), 3),
           _cell(r["final_score_mean"], 3), _cell(r["first_chunk_compiling_s"]),
           (f"{r['setup_column_s']:.1f}, {r['compile_column_s']:.1f}"
            if "setup_column_s" in r else "n/a")] for r in rows]
  notes = "\n".join(f"- {line}" for line in checks(rows))
  commands = "\n".join(f"- {r['arm']}: `{r['command']}`" for r in rows)
  return (common.markdown_table(headers, body) + "\n\nThe issue's bars:\n\n" + notes +
          "\n\nSet-up: from the process's start to its progress bar's first line, timed from "
          "outside; compile: chunk 1 less the steady median (chunks 3..N); chunk walls: "
          "metrics.csv's time/wall_s differences; eval share: time/eval_s over the loop's "
          "wall (HEAD only). Commands:\n\n" + commands)


def save(args: Args, what: dict, rows: list[dict], made_on: tuple[str, str, int],
         software: str, command: str) -> Path:
  """The table, its json (``what``: env, k, seeds, base commit) and each arm's run files."""
  common.RESULTS = args.results
  arms = [r["arm"] for r in rows]
  tag = "" if args.combine or sorted(arms) == sorted(ARMS) else "_" + "_".join(arms)
  name = args.name or f"headline_wall_{what['env']}{tag}"
  data = {**what, "software": software,
          "arms": [{k: v for k, v in r.items() if k != "_work"} for r in rows]}
  md = common.save_results(name, f"run.py's wall, base {what['base_commit']} against HEAD "
                           f"({what['env']}, k {what['k']}, {what['seeds']} seed(s))",
                           software + "\n\n" + table(rows), data, command, made_on=made_on)
  work = rows[0].get("_work")
  for r in rows:  # each arm's run files beside the table
    if work and (Path(work) / r["arm"]).is_dir():
      keep = md.with_suffix("") / r["arm"]
      keep.mkdir(parents=True, exist_ok=True)
      for f in ("metrics.csv", "eval.json", "config.json", "log.txt"):
        if (Path(work) / r["arm"] / f).is_file():
          shutil.copy(Path(work) / r["arm"] / f, keep / f)
  return md


def main(args: Args) -> None:
  command = shlex.join(["python", *sys.argv])
  if args.combine:
    parts = [json.loads(Path(p).read_text()) for p in args.combine]
    rows = [arm for part in parts for arm in part["arms"]]
    devices = {(p["date"], p["device"]) for p in parts}
    made_on = (min(d for d, _ in devices), "+".join(sorted({k for _, k in devices})), 1)
    software = "; ".join(sorted({p.get("software", "") for p in parts}))
    what = {k: parts[0][k] for k in ("env", "k", "seeds", "base_commit")}
  else:
    if unknown := [a for a in args.arms if a not in ARMS]:
      raise SystemExit(f"error: --arms {' '.join(unknown)}: each must be one of {ARMS}")
    kind, count, version = device_kind()
    made_on = (datetime.date.today().isoformat(), kind, count)
    software = f"jax {version} (HEAD's environment for every arm)" + (
        f"; XLA_FLAGS={os.environ['XLA_FLAGS']} in every arm." if os.environ.get("XLA_FLAGS")
        else ".")  # --xla_gpu_deterministic_ops=true: the same seed then trains alike
    rows = run_arms(args)
    what = {"env": args.env, "k": args.k, "seeds": args.seeds, "base_commit": args.base_commit}
  print(table(rows))
  try:
    if args.save:
      print(f"wrote {save(args, what, rows, made_on, software, command)}", file=sys.stderr)
  finally:
    if rows and rows[0].get("_work"):
      shutil.rmtree(rows[0]["_work"], ignore_errors=True)


if __name__ == "__main__":
  main(tyro.cli(Args, description=__doc__))
