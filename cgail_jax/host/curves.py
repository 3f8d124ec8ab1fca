"""``curves.png`` of a run directory: every run of the sweep, drawn from ``metrics.csv``.

Panels, three to a row: the normalised score against env steps and against training wall
time, one line per run (``eval/normalized_score[k=..,seed=..]``), and the discriminator's
mean D on expert (solid) and policy (dashed) samples against env steps; then, against env
steps, the controller's diagnostics (``DIAGNOSTICS``: the std of D on each batch, the share
of each batch at the cap D*(k), the learned reward's std over a rollout) and the training
episodes' (their mean length, the share of steps in states the standard task ends on). A
run without a normalised score (an expert's PPO) plots its return instead; a panel whose
columns a run lacks (BC's, DAgger's, PPO's discriminator) is left out. The host loop
redraws it after a chunk once ``EVERY_S`` seconds have passed since its last drawing, and
when it stops.
"""

from __future__ import annotations

import csv
import os
import re
import sys
from pathlib import Path

import numpy as np

from cgail_jax.host import rundir, sharding

FILENAME = "curves.png"
SCORES = ("eval/normalized_score", "eval/return", "env/episode_return")  # first one present
D_EXPERT, D_POLICY = "disc/expert_D", "disc/policy_D"
# (title, y label, solid column, dashed column or None, y limits or None): one panel each
DIAGNOSTICS = (
    ("std of D: expert (solid), policy (dashed)", "std of D", "disc/expert_D_std",
     "disc/policy_D_std", None),
    ("share at the cap D*(k): expert (solid), policy (dashed)", "share of batch",
     "disc/expert_at_cap", "disc/policy_at_cap", (-0.02, 1.02)),
    ("learned reward: std over a rollout", "std", "disc/reward_std", None, None),
    ("training episodes: mean length", "env steps", "env/episode_length", None, None),
    ("training steps the standard task ends on", "share of steps", "env/unhealthy_fraction",
     None, (-0.02, 1.02)),
)
COLUMNS_A_ROW = 3
# Drawing is slow beside a short run's chunks (docs/history.md, "The host loop"): the
# loop redraws at most this often, and when it stops.
EVERY_S = 30.0


def read_columns(path) -> dict[str, np.ndarray]:
  """``metrics.csv`` as float columns of one length, NaN where a cell is blank (a column
  that joined a resumed run's header late), so every column lines up with ``env_steps``
  (``rundir.read_metrics`` drops blank cells instead)."""
  csv_path = Path(path) / "metrics.csv"
  if not csv_path.is_file():
    return {}
  with open(csv_path, newline="") as f:
    rows = list(csv.DictReader(f))
  names = list(rows[0]) if rows else []
  return {n: np.array([float(r[n]) if r.get(n) not in ("", None) else np.nan for r in rows])
          for n in names if n is not None}


def per_run(columns: dict[str, np.ndarray], name: str,
            labels: list[str]) -> dict[str, np.ndarray]:
  """``name``'s column for each run, by label: its ``name[label]`` columns, else the
  column itself (a single run, or the mean over runs) under the one label."""
  runs = {m.group(1): v for n, v in columns.items()
          if (m := re.fullmatch(re.escape(name) + r"\[(.+)\]", n))}
  if runs:
    return {label: runs[label] for label in labels if label in runs} or runs
  if name in columns:
    return {labels[0] if len(labels) == 1 else "mean over runs": columns[name]}
  return {}


def preload() -> None:
  """Imports what ``plot`` draws with (half a second on the CPU), ahead of its first call."""
  import matplotlib.figure  # noqa: F401


def plot(path, out: Path | None = None) -> Path | None:
  """Draws run directory ``path``'s curves to ``out`` (default ``path/curves.png``);
  returns it, or None while metrics.csv has no row."""
  from matplotlib.figure import Figure  # no pyplot: no global state, no GUI backend
  path = Path(path)
  columns = read_columns(path)
  if "env_steps" not in columns or not len(columns["env_steps"]):
    return None
  config = rundir.RunDir(path).config if (path / rundir.CONFIG).is_file() else {}
  labels = config.get("runs") or ["run"]
  score = next((n for n in SCORES if per_run(columns, n, labels)), None)
  scores = per_run(columns, score, labels) if score else {}
  d_expert, d_policy = (per_run(columns, n, labels) for n in (D_EXPERT, D_POLICY))
  steps = columns["env_steps"]
  wall = columns.get("time/wall_s")
  if wall is not None and not np.isnan(wall).any():  # runs resumed before it counted on
    wall = np.asarray(rundir.cumulative_wall(wall.tolist()))

  diagnostics = [(title, ylabel, per_run(columns, solid, labels),
                  per_run(columns, dashed, labels) if dashed else {}, ylim)
                 for title, ylabel, solid, dashed, ylim in DIAGNOSTICS]
  diagnostics = [d for d in diagnostics if d[2] or d[3]]
  named = list(dict.fromkeys([*labels, *scores, *d_expert, *d_policy,
                              *(label for d in diagnostics for label in (*d[2], *d[3]))]))
  colour = {label: f"C{i % 10}" for i, label in enumerate(named)}
  has_d = bool(d_expert or d_policy)
  panels = 2 + has_d + len(diagnostics)
  cols = min(panels, COLUMNS_A_ROW)
  rows = -(-panels // cols)
  fig = Figure(figsize=(4.2 * cols, 3.4 * rows), layout="constrained")
  axes = fig.subplots(rows, cols, squeeze=False).ravel()
  for ax in axes[panels:]:
    ax.set_axis_off()
  name = score.split("/")[-1].replace("_", " ") if score else "no evaluation logged"
  marker = "." if len(steps) < 30 else None  # a short run's few points stay visible
  for ax, x, xlabel in ((axes[0], steps, "env steps"), (axes[1], wall, "wall time (s)")):
    for label, y in scores.items() if x is not None else ():
      shown = ~np.isnan(y)  # chunks --eval-points left out: joined across, not broken
      ax.plot(x[shown], y[shown], marker=marker, color=colour[label], label=label)
    ax.set(xlabel=xlabel, ylabel=name, title=f"{name} vs {xlabel.split(' (')[0]}")
    ax.grid(alpha=0.3)
  by_steps = ([("D on expert (solid), policy (dashed)", "mean D", d_expert, d_policy,
                (-0.02, 1.02))] if has_d else []) + diagnostics
  for ax, (title, ylabel, solid, dashed, ylim) in zip(axes[2:], by_steps):
    for style, lines in (("-", solid), ("--", dashed)):
      for label, y in lines.items():
        shown = ~np.isnan(y)  # a chunk in which no training episode ended: blank
        ax.plot(steps[shown], y[shown], marker=marker, color=colour[label], linestyle=style)
    ax.set(xlabel="env steps", ylabel=ylabel, title=title)
    if ylim:
      ax.set_ylim(*ylim)
    ax.grid(alpha=0.3)
  if scores and len(scores) <= 12:
    axes[0].legend(fontsize="x-small")
  args = config.get("args", {})
  fig.suptitle(" ".join(str(args[k]) for k in ("env", "algo") if k in args) or path.name)
  out = Path(out) if out is not None else path / FILENAME
  tmp = out.with_name(out.name + ".tmp")  # a viewer never opens half a file
  fig.savefig(tmp, format="png", dpi=100)
  os.replace(tmp, out)
  return out


def update(path) -> None:
  """``plot`` from the host loop, after each chunk: process 0 draws; a failure warns and
  training goes on (the CSV is the record, the picture a convenience)."""
  if not sharding.is_main():
    return
  try:
    plot(path)
  except Exception as e:  # a broken picture must not end a run of hours
    print(f"warning: {Path(path) / FILENAME} not drawn: {type(e).__name__}: {e}",
          file=sys.stderr)
