"""Where run.py's set-up goes: each step before the host loop's first chunk, timed in the
process (the issue of the mission's command's fixed costs asks for each step measured).

  python benchmarks/setup_steps.py -- --env ant --k 10            # any run.py flags after --
  python benchmarks/setup_steps.py --results OUT -- --env hopper --preset smoke --chunks 2

Runs ``experiments/run.py`` in this process with a clock around each of the runner's
set-up steps (the flags' resolution, the demos, the envs, building the learner, the run
directory, placing the sweep, making the chunk and evaluation programs) and jax's own
tracing, lowering and compile events (``jax.monitoring``), split at the loop's start;
prints one table (``--results``: also ``setup_steps_<env>-<card>.md``). Imports: from the
process's start (``/proc``) to this script's first line, then to run.py's modules loaded.
"""

from __future__ import annotations

import collections
import os
import runpy
import sys
import time
from pathlib import Path

STARTED = time.time()
ROOT = Path(__file__).resolve().parents[1]


def process_start() -> float:
  """This process's start, seconds since the epoch (Linux's /proc; else this script's)."""
  try:
    ticks = float(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
    boot = next(float(line.split()[1]) for line in Path("/proc/stat").read_text().splitlines()
                if line.startswith("btime"))
    return boot + ticks / os.sysconf("SC_CLK_TCK")
  except (OSError, StopIteration, IndexError, ValueError):
    return STARTED


def main(argv: list[str]) -> None:
  results = None
  if "--results" in argv[: argv.index("--") if "--" in argv else len(argv)]:
    i = argv.index("--results")
    results, argv = Path(argv[i + 1]), argv[:i] + argv[i + 2:]
  flags = argv[argv.index("--") + 1:] if "--" in argv else argv
  t0 = process_start()
  steps: list[tuple[str, float, float]] = []  # (step, start from t0, seconds)
  jax_events = collections.defaultdict(lambda: [0.0, 0.0])  # event -> [before, after loop]
  loop_started = [None]

  def mark(name: str, start: float, end: float) -> None:
    steps.append((name, start - t0, end - start))

  sys.path.insert(0, str(ROOT))
  import jax.monitoring  # noqa: E402
  imported = time.time()
  from cgail_jax.host import ahead, rundir, runner  # noqa: E402
  mark("python + this script's imports", t0, imported)
  mark("cgail_jax's imports (jax, mujoco, brax, flax, ...)", imported, time.time())

  def on_event(event: str, duration: float, **_) -> None:
    jax_events[event][loop_started[0] is not None] += duration
  jax.monitoring.register_event_duration_secs_listener(on_event)

  def timed(owner, attr: str, name: str) -> None:
    inner = getattr(owner, attr)

    def wrapper(*a, **k):
      start = time.time()
      try:
        return inner(*a, **k)
      finally:
        mark(name, start, time.time())
    setattr(owner, attr, wrapper)

  for owner, attr, name in (
      (runner, "resolve", "flags and recipe resolved"),
      (runner.demos, "load", "demos loaded"),
      (runner.envs, "make_eval_and_train", "envs made"),
      (runner, "build", "learner built"),
      (rundir.RunDir, "create", "run directory written"),
      (runner, "place_sweep", "sweep placed (state made, or its shapes traced ahead)"),
      (runner, "chunk_program", "chunk program made"),
      (runner, "eval_program", "evaluation program made"),
      (ahead.Pending, "then_compile", "evaluation's compile queued ahead")):
    timed(owner, attr, name)
  inner_train = runner.train_chunks

  def train_chunks(*a, **k):
    loop_started[0] = time.time()
    mark("(the host loop starts: set-up ends)", loop_started[0], loop_started[0])
    return inner_train(*a, **k)
  runner.train_chunks = train_chunks

  sys.argv = [str(ROOT / "experiments" / "run.py"), *flags]
  try:
    runpy.run_path(sys.argv[0], run_name="__main__")
  except SystemExit as stop:
    if stop.code not in (None, 0):
      raise
  report(steps, jax_events, loop_started[0], t0, flags, results)


def report(steps, jax_events, loop_started, t0, flags, results) -> None:
  setup = (loop_started - t0) if loop_started else float("nan")
  lines = ["| step | from process start s | seconds |", "|---|---|---|"]
  lines += [f"| {n} | {s:.2f} | {d:.2f} |" for n, s, d in sorted(steps, key=lambda x: x[1])]
  lines += ["", f"Set-up (process start to the loop's start): {setup:.2f} s.", "",
            "| jax event | before the loop s | in the loop s |", "|---|---|---|"]
  for event, (before, after) in sorted(jax_events.items(), key=lambda x: -sum(x[1])):
    if "compile" in event or "trace" in event or "mlir" in event or "cache" in event:
      lines.append(f"| {event} | {before:.2f} | {after:.2f} |")
  text = "\n".join(lines)
  print(text)
  if results is not None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import common
    common.RESULTS = results
    env = flags[flags.index("--env") + 1] if "--env" in flags else "hopper"
    path = common.save_results(f"setup_steps_{env.replace(':', '_')}", "run.py's set-up, "
                               "step by step", text, {"steps": steps, "setup_s": setup,
                                                      "jax_events": dict(jax_events)},
                               "python " + " ".join(sys.argv[:1] + flags))
    print(f"wrote {path}", file=sys.stderr)


if __name__ == "__main__":
  main(sys.argv[1:])
