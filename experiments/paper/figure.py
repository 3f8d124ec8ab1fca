"""Figure 1 of the paper: normalised return against env steps, C-GAIL (each k) and GAIL from
scratch (not the rows warm-started from BC), and beside it against wall-clock seconds."""

from __future__ import annotations

import math
from pathlib import Path

from paper.results_tree import TASK_NAMES, TaskResults, mark
from paper.stats import mean_curve

FIGURE_METHODS = ("cgail", "gail")  # the paper's, from a fresh policy


# Each task's two panels: its curves against env steps, and against the program's wall clock
X_AXES = (("env_steps", "environment steps"), ("wall_s", "wall-clock seconds"))


def figure1(results: dict[str, TaskResults]):
  """The figure: per task, two panels side by side, normalised return against env steps and
  against wall-clock seconds (the program's clock, compilation and evaluations included),
  the seed mean with a min-max band over seeds, for each C-GAIL k and GAIL; dashed lines at
  0 (random) and 1 (expert)."""
  from matplotlib.backends.backend_agg import FigureCanvasAgg
  from matplotlib import colormaps
  from matplotlib.figure import Figure

  tasks_per_row = min(len(results), 2)
  ncols = 2 * tasks_per_row
  nrows = math.ceil(len(results) / tasks_per_row)
  fig = Figure(figsize=(3.6 * ncols, 3.2 * nrows), layout="constrained")
  FigureCanvasAgg(fig)
  axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
  ks = sorted({m.k for tr in results.values() for m in tr.methods.values()
               if m.k is not None and m.method in FIGURE_METHODS})
  color = {k: colormaps["viridis"](0.85 * i / max(len(ks) - 1, 1)) for i, k in enumerate(ks)}
  for i, (task, tr) in enumerate(results.items()):
    curves = [(m, mean_curve(m.curves, tr.reference, f"{task}/{m.name}/curves.csv"))
              for m in tr.methods.values()
              if m.method in FIGURE_METHODS and m.curves is not None]
    for ax, (field, xlabel) in zip(axes[2 * i:2 * i + 2], X_AXES):
      for m, c in curves:
        x = getattr(c, field)
        col = color[m.k] if m.k is not None else "black"
        # a marker where a curve has one point (a run cut after its first chunk), or no line
        ax.plot(x, c.mean, color=col, label=m.label + mark(m), lw=1.5,
                marker="o" if len(x) == 1 else None)
        if len(x) == 1:
          ax.errorbar(x, c.mean, yerr=[c.mean - c.low, c.high - c.mean], color=col,
                      capsize=3, lw=1)
        else:
          ax.fill_between(x, c.low, c.high, color=col, alpha=0.2, lw=0)
      for level in (0.0, 1.0):
        ax.axhline(level, color="grey", ls="--", lw=1)
      if not curves:
        ax.text(0.5, 0.5, "no C-GAIL or GAIL curves", ha="center", transform=ax.transAxes)
      ax.set(title=TASK_NAMES.get(task, task), xlabel=xlabel, ylabel="normalised return")
      if field == "env_steps":
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
      ax.set_xlim(0, ax.get_xlim()[1] * 1.04)  # from 0, with room for a one-point curve
      if curves and field == "env_steps":
        ax.legend(fontsize=8, loc="best")
  for ax in axes[2 * len(results):]:
    ax.set_axis_off()
  fig.suptitle("Normalised return (0 = random, 1 = expert); seed mean, band = min-max over seeds"
               + ("; †: stopped by a time limit (table1.md)" if any(
                   m.cut for tr in results.values() for m in tr.methods.values()) else ""))
  return fig


def plot_figure1(results: dict[str, TaskResults], path: str | Path, dpi: int = 120) -> None:
  """``figure1(results)`` saved to ``path``."""
  figure1(results).savefig(path, dpi=dpi)
