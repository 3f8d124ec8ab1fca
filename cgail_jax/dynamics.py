"""The control-theory model of GAIL's training (paper sections 2-4, eqs. 12-28).

One state-action pair's training dynamic is an ODE in z = (x, y) = (D(s, a), pi(a|s)) on the
domain 0 < x < 1, y > 0, with coefficients c = p(s), E = pi_E(a|s), lambda (entropy), and the
controller gains k (eq. 18) and alpha (eq. 19):

- `gail_field`: plain GAIL, eqs. 14-15. The goal z* = (1/2, E) has dx = 0 (eq. 9) but
  dy = c log(1/2) + c lambda log E + c lambda, generically non-zero (eq. 10).
- `d_controlled_field`: eq. 16-17 with u1 (eq. 18) and u2 = 0, the controller Algorithm 1
  actually trains with. z* is still not an equilibrium: u1 vanishes at x = 1/2.
- `controlled_field`: eq. 20, u1 and u2 both on; z* is an equilibrium for every parameter.

Stability of eq. 20 at z* (eq. 23-25; beta := c lambda + alpha, c > 0, E in (0, 1]):
det J = ((-8 c beta - 4 c^2) E - k beta) / E is linear in E over E, so it is positive on all of
(0, 1] iff -k beta >= 0 and -8 c beta - 4 c^2 - k beta > 0; trace J = (-8cE^2 - kE + beta) / E,
whose numerator is a downward parabola with vertex at E = -k / (16c) <= 0, hence decreasing on
[0, 1] and negative there iff beta <= 0. So, for k >= 0, the exact region is

    alpha < -c lambda - 4 c^2 / (8c + k)                                   (`exact_alpha_bound`)

(for k < 0 it is empty). Assumption 4.1 (a) is beta < 0, (b) is the det condition at E = 1, and
(c) is beta < -k^2 / (32 c): (c) is the parabola's vertex value k^2/(32c) + beta, correctly scaled,
but the vertex lies outside [0, 1], so (c) is stronger than needed. (a) and (b) together are
exactly the region; (c) cuts into it wherever k^2 (8c + k) > 128 c^3 (k > 3.357 c).
Verdict, checked on grids by `compare_regions` (docs/dynamics.md has the numbers): every point
that satisfies Assumption 4.1 is stable for all E in (0, 1] (Theorem 4.2 holds), but Assumption
4.1 rejects stable points at large k; e.g. c = 1, lambda = 0.5, k = 10, alpha = -2 is stable for
every E yet fails (c).

Two properties of the model as printed, kept as printed: every Jacobian is symmetric (the field
is the gradient of c y log x + c E log(1 - x) + c lambda y log y - k (x - 1/2)^2 / 2 + ..., i.e.
eq. 13 ascends V_pi, which eq. 3 minimises), so eigenvalues are real, no focus or centre ever
occurs, and the equilibrium of plain and D-controlled GAIL (which exists for lambda > 0) is a
saddle, since there d(dy)/dy = c lambda / y > 0 and d(dx)/dx < 0.
"""

from __future__ import annotations

import functools
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

Scalar = float | jax.Array


@struct.dataclass
class Params:
  """Coefficients of the one-step model. Every field is traced: float [] or broadcastable."""

  c: Scalar = 1.0  # p(s), the state's probability at this step; > 0
  E: Scalar = 0.5  # pi_E(a|s), the expert's probability of the action; in (0, 1]
  lam: Scalar = 0.5  # lambda, the entropy coefficient of eq. 3
  k: Scalar = 1.0  # discriminator controller gain, eq. 18
  alpha: Scalar = -2.0  # generator controller gain, eq. 19


Field = Callable[[jax.Array, Params], jax.Array]


def gail_field(z: jax.Array, p: Params) -> jax.Array:
  """Plain GAIL, eqs. 14-15. z: float [..., 2] = (x, y); returns dz/dt, float [..., 2]."""
  x, y = z[..., 0], z[..., 1]
  dx = p.c * y / x + p.c * p.E / (x - 1.0)
  dy = p.c * (jnp.log(x) + p.lam * jnp.log(y) + p.lam)
  return jnp.stack([dx, dy], axis=-1)


def discriminator_control(z: jax.Array, p: Params) -> jax.Array:
  """u1 of eq. 18, linear feedback on D. z: float [..., 2]; returns float [...]."""
  return -p.k * (z[..., 0] - 0.5)


def generator_control(z: jax.Array, p: Params) -> jax.Array:
  """u2 of eq. 19, which cancels eq. 15 at z* and adds feedback alpha (y/E - 1). float [...]."""
  return (
      -p.c * p.lam * jnp.log(p.E) - p.c * jnp.log(0.5) - p.c * p.lam
      + p.alpha * z[..., 1] / p.E - p.alpha
  )


def d_controlled_field(z: jax.Array, p: Params) -> jax.Array:
  """Eqs. 16-17 with u2 = 0 (Algorithm 1). z: float [..., 2]; returns float [..., 2]."""
  u1 = discriminator_control(z, p)
  return gail_field(z, p) + jnp.stack([u1, jnp.zeros_like(u1)], axis=-1)


def controlled_field(z: jax.Array, p: Params) -> jax.Array:
  """Eq. 20: eqs. 16-17 with u1 and u2. z: float [..., 2]; returns float [..., 2]."""
  u = jnp.stack([discriminator_control(z, p), generator_control(z, p)], axis=-1)
  return gail_field(z, p) + u


SYSTEMS: dict[str, Field] = {
    "gail": gail_field,
    "d_controlled": d_controlled_field,
    "controlled": controlled_field,
}


def goal(p: Params) -> jax.Array:
  """z* = (D*, pi*) = (1/2, E), eq. 8. Returns float [..., 2] for E of shape [...]."""
  E = jnp.asarray(p.E)
  return jnp.stack([jnp.full_like(E, 0.5), E], axis=-1)


@functools.partial(jax.jit, static_argnums=0)
def goal_residual(field: Field, p: Params) -> jax.Array:
  """f(z*), zero iff the goal is an equilibrium (Definition 3.1). float [..., 2]."""
  return field(goal(p), p)


@functools.partial(jax.jit, static_argnums=0)
def jacobian(field: Field, z: jax.Array, p: Params) -> jax.Array:
  """Jacobian of the field by forward-mode autodiff. z: float [2], scalar p; float [2, 2]."""
  return jax.jacfwd(field)(z, p)


def paper_jacobian(p: Params) -> jax.Array:
  """Eq. 23, the closed-form Jacobian of eq. 20 at z*. float [..., 2, 2]."""
  a = -8.0 * p.c * p.E - p.k
  b = 2.0 * p.c * jnp.ones_like(a)
  d = (p.c * p.lam + p.alpha) / p.E * jnp.ones_like(a)
  return jnp.stack([jnp.stack([a, b], -1), jnp.stack([b, d], -1)], -2)


def paper_det(p: Params) -> jax.Array:
  """Eq. 24, det of eq. 23. float [...]."""
  c, lam, k, al, E = p.c, p.lam, p.k, p.alpha, p.E
  return ((-8 * c**2 * lam - 8 * c * al - 4 * c**2) * E + (-c * k * lam - k * al)) / E


def paper_trace(p: Params) -> jax.Array:
  """Eq. 25, trace of eq. 23. float [...]."""
  return (-8 * p.c * p.E**2 - p.k * p.E + p.c * p.lam + p.alpha) / p.E


@jax.jit
def eigenvalues(J: jax.Array) -> jax.Array:
  """Both eigenvalues of 2x2 matrices in closed form (no LAPACK, so any backend).

  J: float [..., 2, 2]. Returns complex [..., 2], the one with the larger real part first.
  """
  tr = J[..., 0, 0] + J[..., 1, 1]
  det = J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0]
  root = jnp.sqrt((tr**2 - 4.0 * det).astype(jnp.result_type(tr, 1j)))
  # (tr -/+ root) / 2 cancels when |det| << tr^2 (E -> 0 in eq. 23): take the root of larger
  # modulus that way and the other from the product det.
  big = (tr + jnp.where(tr >= 0, 1.0, -1.0) * root) / 2
  small = jnp.where(big == 0, 0.0, det / jnp.where(big == 0, 1.0, big))
  first = big.real >= small.real
  return jnp.stack([jnp.where(first, big, small), jnp.where(first, small, big)], axis=-1)


STABILITY = (
    "stable node", "stable focus", "saddle", "centre",
    "unstable node", "unstable focus", "degenerate",
)


@jax.jit
def classify(J: jax.Array, rtol: float = 1e-6) -> jax.Array:
  """Type of the linearisation dz/dt = J z, as an index into `STABILITY`.

  J: float [..., 2, 2]. Returns int32 [...]. `rtol` (relative to max |J_ij|) decides when det,
  trace or the discriminant count as zero; "degenerate" means a zero eigenvalue (det = 0).
  """
  scale = jnp.max(jnp.abs(J), axis=(-2, -1))
  tr = J[..., 0, 0] + J[..., 1, 1]
  det = J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0]
  det_zero = jnp.abs(det) <= rtol * scale**2
  tr_zero = jnp.abs(tr) <= rtol * scale
  focus = tr**2 - 4.0 * det < -rtol * scale**2
  stable_kind = jnp.where(focus, 1, 0)
  kind = jnp.where(tr < 0, stable_kind, stable_kind + 4)
  kind = jnp.where(tr_zero, 3, kind)
  kind = jnp.where(det < 0, 2, kind)
  return jnp.where(det_zero, 6, kind).astype(jnp.int32)


def _to_domain(w: jax.Array) -> jax.Array:
  """(logit x, log y) -> (x, y): Newton in these coordinates can never leave the domain."""
  return jnp.stack([jax.nn.sigmoid(w[..., 0]), jnp.exp(w[..., 1])], axis=-1)


def newton(field: Field, z0: jax.Array, p: Params, iters: int = 60, max_step: float = 2.0):
  """Damped Newton iterations for field(z) = 0 from z0 (float [2], inside the domain).

  Steps are taken in (logit x, log y) and clipped to length `max_step` there: far from a root
  the full step can be huge and would land where sigmoid/exp saturate and the field is inf.
  Returns (z, residual norm): float [2], float [].
  """
  w0 = jnp.stack([jnp.log(z0[0]) - jnp.log1p(-z0[0]), jnp.log(z0[1])])
  g = lambda w: field(_to_domain(w), p)

  def step(w, _):
    dw = jnp.linalg.solve(jax.jacfwd(g)(w), -g(w))
    dw = dw * jnp.minimum(1.0, max_step / (jnp.linalg.norm(dw) + 1e-30))
    # A singular Jacobian gives a non-finite step: stay put, and fail the residual test.
    return jnp.where(jnp.all(jnp.isfinite(dw)), w + dw, w), None

  w, _ = jax.lax.scan(step, w0, None, length=iters)
  z = _to_domain(w)
  return z, jnp.linalg.norm(field(z, p))


@functools.partial(jax.jit, static_argnums=0)
def _newton_starts(field: Field, starts: jax.Array, p: Params):
  return jax.vmap(lambda z0: newton(field, z0, p))(starts)


def equilibria(field: Field, p: Params, n_starts: int = 8, tol: float = 1e-4) -> np.ndarray:
  """All equilibria found by Newton from an n_starts x n_starts grid of starts in the domain.

  Scalar p. Returns float [m, 2], sorted by x, deduplicated; m = 0 when none converged (say,
  plain GAIL with lambda = 0, whose only zero of dy is at x = 1). A root counts when
  |f(z)| < tol * c, 0 < x < 1 and y > 0 all hold.
  """
  # Same leaf dtypes on every call (a Python float and a jax scalar trace differently), so the
  # jitted Newton compiles once per field.
  p = jax.tree.map(lambda a: jnp.asarray(a, dtype=float), p)
  xs = np.linspace(0.05, 0.95, n_starts)
  ys = np.geomspace(1e-2, 10.0, n_starts)
  starts = jnp.asarray(np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2))
  zs, res = _newton_starts(field, starts, p)
  zs, res = np.asarray(zs), np.asarray(res)
  ok = np.isfinite(res) & (res < tol * float(p.c))
  ok &= (zs[:, 0] > 0) & (zs[:, 0] < 1) & (zs[:, 1] > 0)
  found: list[np.ndarray] = []
  for z in zs[ok]:
    if not any(np.allclose(z, f, rtol=1e-3, atol=1e-5) for f in found):
      found.append(z)
  return np.array(sorted(found, key=lambda z: tuple(z))).reshape(-1, 2)


def assumption_4_1_parts(p: Params) -> dict[str, jax.Array]:
  """The conditions of Assumption 4.1 as printed: "k>0", "a", "b", "c". Each bool [...]."""
  c, lam, k, al = p.c, p.lam, p.k, p.alpha
  return {
      "k>0": jnp.asarray(k > 0),
      "a": c * k * lam + k * al < 0,
      "b": -8 * c**2 * lam - 8 * c * al - 4 * c**2 - c * k * lam - k * al > 0,
      "c": (k**2 + 32 * c * (c * lam + al)) / (32 * c) < 0,
  }


def assumption_4_1(p: Params) -> jax.Array:
  """Assumption 4.1: all of its conditions hold. bool [...] (E is unused)."""
  return functools.reduce(jnp.logical_and, assumption_4_1_parts(p).values())


def exact_alpha_bound(p: Params) -> jax.Array:
  """alpha below which det > 0 and trace < 0 at z* for every E in (0, 1]; c > 0, k >= 0."""
  return -p.c * p.lam - 4 * p.c**2 / (8 * p.c + p.k)


def exact_stable_region(p: Params) -> jax.Array:
  """Closed form of the region where eq. 23 is Hurwitz for all E in (0, 1]. bool [...]."""
  return (p.k >= 0) & (p.alpha < exact_alpha_bound(p))


def _map_params(fn: Callable[[Params], jax.Array], p: Params) -> jax.Array:
  """fn of a scalar-field Params, mapped over p's broadcast shape. Returns [*shape, ...]."""
  leaves = [jnp.asarray(a) for a in jax.tree.leaves(p)]
  shape = jnp.broadcast_shapes(*(a.shape for a in leaves))
  flat = jax.tree.map(lambda a: jnp.broadcast_to(a, shape).ravel(), p)
  out = jax.vmap(fn)(flat)
  return out.reshape(shape + out.shape[1:])


@functools.partial(jax.jit, static_argnums=0)
def max_real_eig_at_goal(field: Field, p: Params) -> jax.Array:
  """Largest real part of the eigenvalues of the autodiff Jacobian at z*. float [p's shape]."""
  return _map_params(lambda q: eigenvalues(jacobian(field, goal(q), q)).real.max(), p)


class RegionComparison(NamedTuple):
  assumption: jax.Array  # bool [K, A] Assumption 4.1 holds at (k_i, alpha_j)
  condition_c: jax.Array  # bool [K, A] its condition (c) holds
  exact: jax.Array  # bool [K, A] closed-form exact region
  numerical: jax.Array  # bool [K, A] max Re eig < 0 at every E of the E grid
  max_real: jax.Array  # float [K, A] max over the E grid of the largest real part


def compare_regions(p: Params, ks: jax.Array, alphas: jax.Array, Es: jax.Array):
  """Assumption 4.1 vs the exact stable region of eq. 20 on a (k, alpha) grid.

  p: scalar c and lam (its E, k, alpha are ignored); ks float [K]; alphas float [A];
  Es float [n], the E grid in (0, 1] the numerical check maximises over (include 1: the
  det condition binds there). Returns (RegionComparison, counts: dict[str, int]).
  """
  grid = p.replace(k=ks[:, None], alpha=alphas[None, :])
  on_e = jax.tree.map(lambda a: jnp.asarray(a)[..., None], grid).replace(E=Es)
  max_real = max_real_eig_at_goal(controlled_field, on_e).max(axis=-1)
  cmp = RegionComparison(
      assumption=assumption_4_1(grid), condition_c=assumption_4_1_parts(grid)["c"],
      exact=exact_stable_region(grid),
      numerical=max_real < 0, max_real=max_real,
  )
  a, cc, e, n = map(np.asarray, (cmp.assumption, cmp.condition_c, cmp.exact, cmp.numerical))
  counts = {
      "points": a.size, "assumption_4_1": int(a.sum()), "exact": int(e.sum()),
      "numerical": int(n.sum()), "exact_not_assumption": int((e & ~a).sum()),
      "exact_not_c": int((e & ~cc).sum()),
      "assumption_not_stable": int((a & ~n).sum()), "exact_vs_numerical": int((e != n).sum()),
  }
  return cmp, counts
