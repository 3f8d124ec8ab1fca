"""Phase portraits, stability map and eigenvalue table of the control-theory model of GAIL.

    python experiments/dynamics.py [--out results/control_theory/dynamics] [--force]

Writes phase_{gail,d_controlled,controlled}.png, distance_to_goal.png and stability_map.png,
and prints, for each system and k, the residual and eigenvalues at z* = (1/2, E) and the
equilibria actually found. Defaults (c = 1, E = 0.5, lambda = 0.5, alpha = -2) put eq. 20 in the
exact stable region for every k >= 0 (alpha < -c lambda - 4c^2/(8c + k) = -1 at worst, k = 0),
while Assumption 4.1 holds only for 0 < k < 6.93 (its (c) needs k^2 < 32 c (-c lambda - alpha)),
so k = 0 and k = 10 show stable points the assumption rejects. lambda = 0.5 rather than GAIL's
usual ~1e-3 keeps plain GAIL's equilibrium, y = x^(-1/lambda) / e, inside the plotted box.
"""

from __future__ import annotations

import dataclasses
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

from cgail_jax import dynamics as dy
from cgail_jax import dynamics_trajectories as trajectories
from cgail_jax import dynamics_plots as plots
from cgail_jax.host import compile_cache

OUTPUTS = ("phase_gail.png", "phase_d_controlled.png", "phase_controlled.png",
           "distance_to_goal.png", "stability_map.png")
TITLES = {"gail": "plain GAIL (eq. 14-15)", "d_controlled": "D-controlled (u2 = 0)",
          "controlled": "fully controlled (eq. 20)"}


@dataclasses.dataclass
class Config:
  out: pathlib.Path = pathlib.Path("results/control_theory/dynamics")
  """Directory the PNGs are written to (created if missing)."""
  force: bool = False
  """Overwrite PNGs already in --out."""
  compile_cache: compile_cache.Flag = True
  c: float = 1.0
  """p(s), the state's probability; scales every term but the controllers'."""
  E: float = 0.5
  """pi_E(a|s), the expert's probability of the action, in (0, 1]."""
  lam: float = 0.5
  """lambda, the entropy coefficient."""
  alpha: float = -2.0
  """Generator controller gain (eq. 19)."""
  ks: tuple[float, ...] = (0.0, 0.1, 1.0, 10.0)
  """Discriminator controller gains (eq. 18), one phase-portrait panel each."""
  starts: tuple[tuple[float, float], ...] = (
      (0.15, 0.2), (0.85, 0.2), (0.15, 1.3), (0.85, 1.3), (0.5, 0.05), (0.3, 0.7),
  )
  """Initial (x, y) of the plotted trajectories."""
  t1: float = 10.0
  """Integration horizon."""
  n_save: int = 401
  """Saved points per trajectory."""
  stream_grid: int = 41
  """Points per axis of the vector-field grid."""
  map_k_max: float = 20.0
  """Stability map: k runs over [0, map_k_max]."""
  map_alpha_range: tuple[float, float] = (-15.0, 1.0)
  """Stability map: alpha range."""
  map_size: int = 161
  """Stability map: grid points per axis."""
  map_n_E: int = 200
  """Stability map: E grid size (log-spaced down to 1e-4, and including 1)."""
  dpi: int = 120
  """Resolution of the PNGs."""


def _checked_outputs(cfg: Config) -> list[pathlib.Path]:
  """Validates cfg and returns the files main writes. Raises ValueError on a bad value and
  FileExistsError if a file exists and --force is off (cli.guarded turns both into one line
  on stderr and exit code 2)."""
  if cfg.c <= 0 or not 0 < cfg.E <= 1:
    raise ValueError(f"need --c > 0 and 0 < --E <= 1 (probabilities), got c={cfg.c}, E={cfg.E}")
  if not all(0 < x < 1 and y > 0 for x, y in cfg.starts):
    raise ValueError(f"--starts must lie in the domain 0 < x < 1, y > 0, got {cfg.starts}")
  if min(cfg.map_size, cfg.n_save, cfg.stream_grid) < 2 or cfg.map_n_E < 1 or cfg.t1 <= 0:
    raise ValueError("need --map-size, --n-save, --stream-grid >= 2, --map-n-E >= 1, --t1 > 0")
  paths = [cfg.out / name for name in OUTPUTS]
  existing = [p for p in paths if p.exists()]
  if existing and not cfg.force:
    raise FileExistsError(f"{existing[0]} exists (pass --force to overwrite, or another --out)")
  return paths


def _kind(field: dy.Field, z, q: dy.Params) -> str:
  return dy.STABILITY[int(dy.classify(dy.jacobian(field, jnp.asarray(z), q)))]


def _eigs(J) -> str:
  ev = [complex(e) for e in np.asarray(dy.eigenvalues(J))]
  return ", ".join(f"{e.real:+.3f}" + (f"{e.imag:+.3f}j" if e.imag else "") for e in ev)


def eigen_table(p: dy.Params, ks) -> list[str]:
  """Rows: system, k, |f(z*)|, eigenvalues and type at z*, whether Assumption 4.1 and the exact
  region hold, and the equilibria found with their types. Plain GAIL gets one row (no k)."""
  rows = [f"{'system':<13}{'k':>6}{'|f(z*)|':>10}  {'eigenvalues at z*':<24}"
          f"{'type at z*':<15}{'4.1':>4}{'exact':>6}  equilibria found (x, y): type"]
  yes_no = lambda b: "yes" if bool(b) else "no"
  for name, field in dy.SYSTEMS.items():
    for k in [ks[0]] if name == "gail" else ks:
      q = p.replace(k=float(k))
      res = float(jnp.linalg.norm(dy.goal_residual(field, q)))
      z_goal = dy.goal(q)
      # The linearisation only says something about z* where z* is an equilibrium.
      kind = _kind(field, z_goal, q) if res < 1e-8 * q.c else "not equilib."
      eqs = [f"({z[0]:.3f}, {z[1]:.3f}): {_kind(field, z, q)}"
             for z in dy.equilibria(field, q)] or ["none in 0<x<1, y>0"]
      k_col = "any" if name == "gail" else f"{k:g}"
      # Assumption 4.1 and the exact region are conditions on eq. 20 only.
      conditions = f"{yes_no(dy.assumption_4_1(q)):>4}{yes_no(dy.exact_stable_region(q)):>6}"
      rows.append(
          f"{name:<13}{k_col:>6}{res:>10.2e}  {_eigs(dy.jacobian(field, z_goal, q)):<24}"
          f"{kind:<15}{conditions if name == 'controlled' else '-':>10}  {'; '.join(eqs)}"
      )
  return rows


def main(cfg: Config) -> list[pathlib.Path]:
  """Computes everything, writes the PNGs and returns their paths."""
  paths = _checked_outputs(cfg)
  cfg.out.mkdir(parents=True, exist_ok=True)
  # float64, scoped to this call: the controlled trajectories reach |z - z*| ~ 1e-8 by t = 10,
  # which float32 and its solver tolerances would blur into a noise floor near 1e-5.
  with jax.enable_x64(True):
    p = dy.Params(c=cfg.c, E=cfg.E, lam=cfg.lam, k=0.0, alpha=cfg.alpha)
    trajs = _phase_portraits(cfg, p)
    fig, axes = plots.new_figure(2)
    for ax, name in zip(axes, ("d_controlled", "controlled")):
      plots.distance_plot(ax, trajs[name], cfg.ks, title=TITLES[name])
    plots.save(fig, cfg.out / "distance_to_goal.png", cfg.dpi)

    map_ks = jnp.linspace(0.0, cfg.map_k_max, cfg.map_size)
    map_alphas = jnp.linspace(*cfg.map_alpha_range, cfg.map_size)
    Es = jnp.geomspace(1e-4, 1.0, cfg.map_n_E)
    cmp, counts = dy.compare_regions(p, map_ks, map_alphas, Es)
    fig, axes = plots.new_figure(2, panel_size=(5.5, 4.2))
    plots.stability_map(fig, axes, np.asarray(map_ks), np.asarray(map_alphas), cmp, p)
    plots.save(fig, cfg.out / "stability_map.png", cfg.dpi)

    print("\n".join(eigen_table(p, cfg.ks)))
  left = {n: int(np.asarray(t.left_domain).sum()) for n, t in trajs.items()}
  print(f"trajectories that left the domain (of {len(cfg.starts)} starts x k): {left}")
  print(f"stability map (k in [0, {cfg.map_k_max:g}], alpha in {cfg.map_alpha_range}): {counts}")
  return paths


def _phase_portraits(cfg: Config, p: dy.Params) -> dict[str, trajectories.Trajectory]:
  """Integrates each system from cfg.starts for every k and writes phase_<system>.png."""
  ks, starts = jnp.asarray(cfg.ks), jnp.asarray(cfg.starts)
  trajs = {}
  for name, field in dy.SYSTEMS.items():
    # Plain GAIL has no k: integrate and draw it once.
    sys_ks = ks[:1] if name == "gail" else ks
    trajs[name] = trajectories.simulate(field, starts, sys_ks, p, cfg.t1, n_save=cfg.n_save,
                              rtol=1e-8, atol=1e-10)
    fig, axes = plots.new_figure(len(sys_ks))
    for ax, k, zs in zip(axes, sys_ks, np.asarray(trajs[name].zs)):
      title = TITLES[name] + ("" if name == "gail" else f", k = {float(k):g}")
      stream = plots.phase_portrait(ax, field, p.replace(k=k), zs,
                                    n_grid=cfg.stream_grid, title=title)
    fig.colorbar(stream.lines, ax=axes[-1], label="log10 |f(z)|")
    plots.save(fig, cfg.out / f"phase_{name}.png", cfg.dpi)
  return trajs


if __name__ == "__main__":
  # Imported here, not at the top: cli pulls in the MJX tasks, which main does not need.
  from cgail_jax.host import cli

  sys.exit(cli.guarded(lambda: main(cli.parse(Config))))
