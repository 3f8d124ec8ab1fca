"""Issue 8's comparison: discriminator-only controlled GAIL (alpha = 0) against the fully
controlled one (alpha != 0, the generator's controller of ``generator_control.py``).

One task, one ``runner.run`` of ``--algo cgail --k K --alpha 0,A.. --seeds S``: every
(alpha, seed) is a run of the same vmapped program, so the two arms share k, every other
hyper-parameter, the seeds' keys and the env steps. Per run:

* ``final``: the normalised score of the last evaluation (``eval.json``);
* ``oscillation``: the population std of the normalised score over the evaluations in
  the last 20% of training, i.e. those at env steps >= 0.8 x the run's last evaluation
  step (the issue's measure; at 20 chunks, the last 4 evaluations).

Written: ``<results>/<task>.json`` (per run numbers, the config, device, commit, wall
time) and ``<results>/<task>.md`` (mean +- std over seeds per alpha). The run directory goes
to ``<runs-dir>/<task>`` (default ``runs/generator_control/<task>``).
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import json
import time
from pathlib import Path

import numpy as np

from cgail_jax import checkpoint, envs
from cgail_jax.host import cli, compile_cache, runner
from cgail_jax.host.config import RunConfig
from cgail_jax.host.settings import run_label
from paper.report import last_part, oscillation  # the measure Table 1's report uses
_RUN = RunConfig()


@dataclasses.dataclass
class Args:
  env: str = "hopper"
  """Task: ant, halfcheetah, hopper, swimmer, walker2d (or the pointmass probe)."""
  k: float = 1.0
  """The discriminator controller's gain, shared by both arms."""
  alpha: str = "0,-0.1"
  """Generator controller gains, comma separated; must hold 0 (the D-only arm) and one
  other value at least."""
  seeds: int = 5
  seed: int = 0
  """The first seed: runs use seeds seed .. seed + seeds - 1 (to add seeds to a report)."""
  total_steps: int | None = None
  """Env steps per run (None: the runner's, 1e7)."""
  num_envs: int | None = None
  chunks: int = _RUN.chunks
  """Evaluations per run; the oscillation uses those in the last 20%."""
  eval_episodes: int = _RUN.eval_episodes
  density_steps: int | None = None
  """BC steps fitting the expert density (None: the runner's)."""
  results: Path = Path("results/control_theory/generator_control")
  runs_dir: Path = Path("runs/generator_control")
  force: bool = False
  """Replace existing results for the task and its run directory."""
  compile_cache: compile_cache.Flag = True
  max_seconds: float | None = None


def alphas(args: Args) -> list[float]:
  values = RunConfig(alpha=args.alpha).alphas()
  if 0.0 not in values or len(set(values)) < 2:
    raise ValueError(f"--alpha {args.alpha}: needs 0 (the discriminator-only arm) and at "
                     "least one other value")
  return values


def per_run(run_dir: Path, run_eval: dict, with_alpha: bool) -> list[dict]:
  """Each run's (k, alpha, seed), final normalised score and oscillation, from its
  ``eval.json`` (``run_eval``) and ``metrics.csv``."""
  with open(run_dir / "metrics.csv", newline="") as f:
    table = list(csv.DictReader(f))
  steps = np.asarray([float(r["env_steps"]) for r in table])
  in_last = int(last_part(steps).sum())
  rows = []
  for r in run_eval["runs"]:
    alpha = r.get("alpha", 0.0)
    label = run_label(r["k"], alpha, r["seed"], with_alpha)
    curve = np.asarray([float(row[f"eval/normalized_score[{label}]"]) for row in table])
    rows.append({"k": r["k"], "alpha": alpha, "seed": r["seed"],
                 "final": r["normalized_score"], "return": r["return_mean"],
                 "oscillation": oscillation(steps, curve),
                 "evaluations_in_last_20pct": in_last})
  return rows


def summary_table(task: str, rows: list[dict]) -> str:
  lines = ["| alpha | arm | normalised score (final) | oscillation (std, last 20%) | "
           "return (final) | seeds |", "|---|---|---|---|---|---|"]
  for alpha in sorted({r["alpha"] for r in rows}, key=lambda a: (a != 0, abs(a))):
    sel = [r for r in rows if r["alpha"] == alpha]
    f, o, ret = (np.asarray([r[key] for r in sel]) for key in ("final", "oscillation",
                                                               "return"))
    arm = "D only (controlled GAIL)" if alpha == 0 else "D and generator"
    lines.append(f"| {alpha:g} | {arm} | {f.mean():.3f} ± {f.std():.3f} | "
                 f"{o.mean():.3f} ± {o.std():.3f} | {ret.mean():.1f} ± {ret.std():.1f} | "
                 f"{len(sel)} |")
  return "\n".join(lines)


def compare(args: Args, command: str | None = None) -> Path:
  """Checks, runs the grid, writes ``<results>/<env>.{json,md}``; returns the md path."""
  envs.task_spec(args.env)
  values = alphas(args)
  md, js = args.results / f"{args.env}.md", args.results / f"{args.env}.json"
  for path in (md, js):
    if path.exists() and not args.force:
      raise FileExistsError(f"{path}: results exist (pass --force to replace them)")
  cfg = RunConfig(env=args.env, algo="cgail", k=f"{args.k:g}",
                  alpha=",".join(f"{a:g}" for a in values), seeds=args.seeds, seed=args.seed,
                  total_steps=args.total_steps, num_envs=args.num_envs, chunks=args.chunks,
                  eval_episodes=args.eval_episodes, density_steps=args.density_steps,
                  out=args.runs_dir / args.env, force=args.force,
                  max_seconds=args.max_seconds)
  cfg.validate()
  started = time.time()
  run_dir = runner.run(cfg)
  wall = time.time() - started
  run_eval = checkpoint.read_json(run_dir / "eval.json")
  rows = per_run(run_dir, run_eval, with_alpha=True)
  table = summary_table(args.env, rows)
  steps = run_eval["steps_per_run"]
  device, date = cli.device_description(), datetime.date.today().isoformat()
  commit = run_eval["commit"]  # the code that trained (the checkout may have moved on)
  header = (f"# Generator controller on {args.env}: D-only vs fully controlled GAIL\n\n"
            f"Date: {date}. Device: {device}. Commit: {commit}.\n"
            f"Command: `{command or 'paper.generator_report.compare'}`\n"
            f"k = {args.k:g} for every run; {steps:,} env steps per run; {args.seeds} seeds "
            f"({args.seed}-{args.seed + args.seeds - 1}); "
            f"one vmapped program, {wall:.0f} s wall (compilation and evaluations "
            f"included).\n\nMean ± std over seeds. Oscillation: std of the normalised "
            f"score over the evaluations in the last 20% of training.\n\n")
  args.results.mkdir(parents=True, exist_ok=True)
  js.write_text(json.dumps({
      "task": args.env, "date": date, "device": device, "commit": commit,
      "command": command, "k": args.k, "steps_per_run": steps, "wall_s": round(wall, 1),
      "run_dir": str(run_dir), "runs": rows}, indent=2) + "\n")
  md.write_text(header + table + "\n")
  print(table)
  return md
