"""Figures for the control-theory model in `cgail_jax.dynamics`: phase portraits, the
(k, alpha) stability map, and distance to the goal over time.

Figures are `matplotlib.figure.Figure`s on an Agg canvas, never pyplot, so nothing here touches
global matplotlib state or needs a display.
"""

from __future__ import annotations

import pathlib
from typing import Sequence

import jax.numpy as jnp
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from cgail_jax import dynamics as dy
from cgail_jax.dynamics_trajectories import Trajectory

_KIND_MARKERS = {"stable node": "o", "saddle": "X", "stable focus": "o", "centre": "s"}


def new_figure(n_panels: int, panel_size: tuple[float, float] = (4.2, 3.6)):
  """A 1 x n_panels Agg figure. Returns (figure, axes: list of n_panels Axes)."""
  fig = Figure(figsize=(panel_size[0] * n_panels, panel_size[1]), layout="constrained")
  FigureCanvasAgg(fig)
  return fig, list(np.atleast_1d(fig.subplots(1, n_panels)))


def save(fig: Figure, path: pathlib.Path, dpi: int = 120) -> pathlib.Path:
  """Writes fig as a PNG at path and returns the path."""
  fig.savefig(path, dpi=dpi)
  return path


def phase_portrait(
    ax, field: dy.Field, p: dy.Params, zs: np.ndarray | None = None,
    x_range: tuple[float, float] = (0.01, 0.99), y_range: tuple[float, float] = (0.01, 1.5),
    n_grid: int = 41, title: str = "",
):
  """Streamlines of `field` on a box of the domain, trajectories, z* and the equilibria.

  Streamlines show direction only, coloured by log10 |f|: the field is singular at x = 0, 1,
  so arrows scaled by speed would show nothing but the edges. zs: float [B, T, 2] trajectories
  (nan after they stopped); a cross marks where one left the domain. Returns the streamplot.
  """
  xs, ys = np.linspace(*x_range, n_grid), np.linspace(*y_range, n_grid)
  grid = np.stack(np.meshgrid(xs, ys), axis=-1)
  f = np.asarray(field(jnp.asarray(grid), p))
  speed = np.hypot(f[..., 0], f[..., 1])
  stream = ax.streamplot(
      xs, ys, f[..., 0] / speed, f[..., 1] / speed, color=np.log10(speed),
      cmap="viridis", density=1.1, linewidth=0.6, arrowsize=0.7,
  )
  for traj in [] if zs is None else zs:
    kept = traj[np.all(np.isfinite(traj), axis=-1)]
    (line,) = ax.plot(kept[:, 0], kept[:, 1], lw=1.6)
    ax.plot(*kept[0], "o", ms=4, color=line.get_color())
    if len(kept) < len(traj):
      ax.plot(*kept[-1], "x", ms=7, mew=2, color=line.get_color())
  goal = np.asarray(dy.goal(p))
  ax.plot(*goal, "*", ms=14, color="gold", mec="k", label="goal z* = (1/2, E)")
  for z in dy.equilibria(field, p):
    kind = dy.STABILITY[int(dy.classify(dy.jacobian(field, jnp.asarray(z), p)))]
    ax.plot(*z, _KIND_MARKERS.get(kind, "D"), ms=8, mfc="none", mec="crimson", mew=2,
            label=f"equilibrium: {kind}")
  ax.set(xlim=x_range, ylim=y_range, xlabel="x = D(s, a)", ylabel="y = pi(a|s)", title=title)
  ax.legend(loc="upper right", fontsize=7)
  return stream


# Categories of the stability map, in colour order.
_MAP_CLASSES = ("unstable", "stable, 4.1 fails", "4.1 holds, stable", "4.1 holds, unstable")


def stability_map(fig: Figure, axes, ks: np.ndarray, alphas: np.ndarray,
                  cmp: dy.RegionComparison, p: dy.Params):
  """Left: Assumption 4.1 against the numerical stable region on a (k, alpha) grid, with the
  closed-form boundaries. Right: max over E of the largest real part of eq. 23's eigenvalues.

  ks float [K], alphas float [A], cmp from `dy.compare_regions` on that grid; p: scalar c, lam.
  """
  a, n = np.asarray(cmp.assumption), np.asarray(cmp.numerical)
  cls = np.where(a, np.where(n, 2, 3), np.where(n, 1, 0))
  cmap = ListedColormap(["#d9d9d9", "#9ecae1", "#3182bd", "#e6550d"])
  mesh = axes[0].pcolormesh(ks, alphas, cls.T, cmap=cmap, vmin=-0.5, vmax=3.5, shading="nearest")
  cbar = fig.colorbar(mesh, ax=axes[0], ticks=range(4))
  cbar.ax.set_yticklabels(_MAP_CLASSES, fontsize=7)
  k_line = np.linspace(ks.min(), ks.max(), 400)
  exact = np.asarray(dy.exact_alpha_bound(p.replace(k=k_line)))
  bound_c = -p.c * p.lam - k_line**2 / (32 * p.c)
  axes[0].plot(k_line, exact, "k-", lw=1.5, label="det > 0 for all E, i.e. (b)")
  axes[0].plot(k_line, bound_c, "r--", lw=1.5, label="(c): k^2 + 32c(c lam + alpha) = 0")
  axes[0].set(ylim=(alphas.min(), alphas.max()), xlabel="k", ylabel="alpha",
              title=f"Assumption 4.1 vs stability (c={p.c:g}, lambda={p.lam:g})")
  axes[0].legend(loc="lower left", fontsize=7)
  # Near E = 0 the eigenvalues grow like (c lambda + alpha) / E; clip so the sign shows.
  m = np.clip(np.asarray(cmp.max_real), -10.0, 10.0)
  heat = axes[1].pcolormesh(ks, alphas, m.T, cmap="RdBu_r", shading="nearest", vmin=-10, vmax=10)
  axes[1].contour(ks, alphas, m.T, levels=[0.0], colors="k", linewidths=1.5)
  fig.colorbar(heat, ax=axes[1], label="max over E of max Re eig (clipped to +-10)")
  axes[1].set(xlabel="k", ylabel="alpha", title="largest real part at z* over E in (0, 1]")


def distance_plot(ax, traj: Trajectory, ks: Sequence[float], title: str = ""):
  """|z(t) - z*| on a log scale, one colour per gain k. traj from
  `dynamics_trajectories.simulate`, batch [K, B]."""
  ts, dist = np.asarray(traj.ts), np.asarray(traj.distance)
  colors = [f"C{i}" for i in range(len(ks))]
  for k, color, per_k in zip(ks, colors, dist):
    for j, d in enumerate(per_k):
      label = f"k = {k:g}" if j == 0 else None
      ax.semilogy(ts, d, color=color, lw=1.0, alpha=0.8, label=label)
  ax.set(xlabel="t", ylabel="|z(t) - z*|", title=title)
  ax.legend(fontsize=7)
