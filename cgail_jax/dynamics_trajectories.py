"""Trajectories of the control-theory model (``dynamics``): its ODE solved from many starts
and gains at once with diffrax, stopped at the edge of the domain 0 < x < 1, y > 0."""

from __future__ import annotations

import functools
from typing import NamedTuple

import diffrax
import jax
import jax.numpy as jnp

from cgail_jax.dynamics import Field, Params, Scalar, goal


class Trajectory(NamedTuple):
  ts: jax.Array  # float [T] save times
  zs: jax.Array  # float [..., T, 2] states; nan after the solve stopped
  distance: jax.Array  # float [..., T] |z(t) - z*|; nan after the solve stopped
  left_domain: jax.Array  # bool [...] stopped at the edge of 0 < x < 1, y > 0
  failed: jax.Array  # bool [...] stopped for another reason (max_steps, ...)


def _solve(field, z0, p, ts, rtol, atol, margin, max_steps):
  """One diffrax solve; returns zs float [T, 2] (nan once stopped), left, failed: bool []."""

  def outside(t, z, args, **kwargs):
    # The field is singular at x = 0, 1 and undefined for y <= 0: stop just before.
    x, y = z[0], z[1]
    bad = (x <= margin) | (x >= 1.0 - margin) | (y <= margin)
    return bad | ~jnp.all(jnp.isfinite(z))

  sol = diffrax.diffeqsolve(
      diffrax.ODETerm(lambda t, z, args: field(z, p)), diffrax.Tsit5(),
      t0=ts[0], t1=ts[-1], dt0=None, y0=z0, saveat=diffrax.SaveAt(ts=ts),
      stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
      event=diffrax.Event(outside), max_steps=max_steps, throw=False,
  )
  left = sol.result == diffrax.RESULTS.event_occurred
  failed = (sol.result != diffrax.RESULTS.successful) & ~left
  zs = jnp.where(jnp.isfinite(sol.ys), sol.ys, jnp.nan)
  return zs, left, failed


@functools.partial(jax.jit, static_argnums=0, static_argnames=("n_save", "max_steps"))
def simulate(
    field: Field, z0s: jax.Array, ks: jax.Array, p: Params, t1: Scalar, n_save: int = 201,
    rtol: float = 1e-5, atol: float = 1e-7, margin: float = 1e-6, max_steps: int = 16384,
) -> Trajectory:
  """Trajectories from every start in z0s for every gain in ks (Tsit5, adaptive PID steps).

  z0s: float [B, 2] inside the domain; ks: float [K], replacing p.k; p scalar otherwise.
  Saves at n_save times in [0, t1]. Returns a Trajectory with batch shape [K, B]. Jitted;
  field, n_save and max_steps are static, so a new one compiles anew.
  """
  ts = jnp.linspace(0.0, t1, n_save)
  run = lambda z0, k: _solve(field, z0, p.replace(k=k), ts, rtol, atol, margin, max_steps)
  zs, left, failed = jax.vmap(jax.vmap(run, (0, None)), (None, 0))(z0s, ks)
  distance = jnp.linalg.norm(zs - goal(p), axis=-1)
  return Trajectory(ts=ts, zs=zs, distance=distance, left_domain=left, failed=failed)
