"""Tests of the control-theory model (cgail_jax.dynamics) against hand-worked values, the paper's
closed forms (eqs. 9-10, 23-25), numpy/scipy references and a plain RK4 loop."""

import importlib.util
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

from cgail_jax import dynamics as dy
from cgail_jax import dynamics_trajectories as dtraj

ROOT = pathlib.Path(__file__).resolve().parents[1]
K_STAR = 3.3571470  # real root of k^2 (8 + k) = 128: where (c) starts to bind, for c = 1


@pytest.fixture(autouse=True)
def x64():
  """float64 for this module's tests only; the context restores the flag afterwards."""
  with jax.enable_x64(True):
    yield


def random_params(seed: int, n: int) -> dy.Params:
  """n random parameter sets with c, E in (0, 1], lam > 0, k > 0, alpha of either sign."""
  r = np.random.default_rng(seed)
  return dy.Params(
      c=r.uniform(0.1, 1.0, n), E=r.uniform(0.05, 1.0, n), lam=r.uniform(0.01, 2.0, n),
      k=r.uniform(0.0, 10.0, n), alpha=r.uniform(-10.0, 3.0, n),
  )


def per_point(p: dy.Params):
  """The n scalar Params of a batch."""
  n = len(p.c)
  return [jax.tree.map(lambda a: float(a[i]), p) for i in range(n)]


def test_plain_goal_residual_is_zero_in_x_only():
  p = random_params(0, 50)
  res = np.asarray(dy.goal_residual(dy.gail_field, p))
  c, E, lam = p.c, p.E, p.lam
  np.testing.assert_allclose(res[:, 0], 0.0, atol=1e-12)  # eq. 9
  np.testing.assert_allclose(res[:, 1], c * np.log(0.5) + c * lam * np.log(E) + c * lam,
                             rtol=1e-12)  # eq. 10
  assert np.all(np.abs(res[:, 1]) > 1e-6)


def test_u1_alone_leaves_goal_off_equilibrium():
  p = random_params(1, 50)
  res = np.asarray(dy.goal_residual(dy.d_controlled_field, p))
  np.testing.assert_allclose(res, np.asarray(dy.goal_residual(dy.gail_field, p)), atol=1e-12)
  assert np.all(np.abs(res[:, 1]) > 1e-6)
  # Its real equilibrium, a saddle, is where dy = 0 forces y = x^(-1/lam) / e.
  q = dy.Params(c=1.0, E=0.5, lam=0.5, k=1.0, alpha=-2.0)
  h = lambda x: np.exp(-1) * x ** (-1 - 1 / 0.5) - 0.5 / (1 - x) - (x - 0.5)
  x = brentq(h, 1e-3, 1 - 1e-9, xtol=1e-14)
  (z,) = dy.equilibria(dy.d_controlled_field, q)
  np.testing.assert_allclose(z, [x, np.exp(-1) * x ** (-1 / 0.5)], rtol=1e-8)
  assert dy.STABILITY[int(dy.classify(dy.jacobian(dy.d_controlled_field, z, q)))] == "saddle"


def test_plain_equilibria_match_reduction_and_vanish_without_entropy():
  q = dy.Params(c=0.7, E=0.3, lam=0.8)
  h = lambda x: np.exp(-1) * x ** (-1 - 1 / 0.8) - 0.3 / (1 - x)
  x = brentq(h, 1e-3, 1 - 1e-9, xtol=1e-14)
  found = dy.equilibria(dy.gail_field, q)
  np.testing.assert_allclose(found, [[x, 0.3 * x / (1 - x)]], rtol=1e-8)
  # lambda = 0: dy = c log x vanishes only at x = 1, outside the domain.
  assert dy.equilibria(dy.gail_field, q.replace(lam=0.0)).shape == (0, 2)


def test_controlled_goal_residual_is_zero():
  p = random_params(2, 50)
  np.testing.assert_allclose(dy.goal_residual(dy.controlled_field, p), 0.0, atol=1e-12)


def test_autodiff_jacobian_det_trace_match_eqs_23_to_25():
  for q in per_point(random_params(3, 20)):
    J = np.asarray(dy.jacobian(dy.controlled_field, dy.goal(q), q))
    np.testing.assert_allclose(J, dy.paper_jacobian(q), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(J), dy.paper_det(q), rtol=1e-10)
    np.testing.assert_allclose(np.trace(J), dy.paper_trace(q), rtol=1e-10)
  default = dy.Params()  # c = 1, E = 1/2, lam = 1/2, k = 1, alpha = -2, worked by hand
  np.testing.assert_allclose(dy.paper_jacobian(default), [[-5.0, 2.0], [2.0, -3.0]])


def test_eigenvalues_match_numpy_including_ill_conditioned():
  r = np.random.default_rng(4)
  Js = np.concatenate([r.normal(size=(100, 2, 2)), [[[-8e-4, 2.0], [2.0, -1.4e4]]]])
  ours = np.asarray(dy.eigenvalues(jnp.asarray(Js)))
  ref = np.linalg.eigvals(Js)
  # Real parts in our order (larger first); a complex pair's imaginary parts in either order.
  np.testing.assert_allclose(ours.real, -np.sort(-ref.real, axis=-1), rtol=1e-9, atol=1e-12)
  np.testing.assert_allclose(np.sort(ours.imag, -1), np.sort(ref.imag, -1), rtol=1e-9, atol=1e-12)
  np.testing.assert_allclose(ours[-1].real, [-8e-4 + 4 / 1.4e4, -1.4e4], rtol=1e-6)


@pytest.mark.parametrize("J, kind", [
    ([[-1, 0], [0, -2]], "stable node"), ([[-1, 2], [-2, -1]], "stable focus"),
    ([[1, 0], [0, -1]], "saddle"), ([[0, 1], [-1, 0]], "centre"),
    ([[1, 0], [0, 2]], "unstable node"), ([[1, 2], [-2, 1]], "unstable focus"),
    ([[0, 0], [0, -1]], "degenerate"), ([[-1, 1], [0, -1]], "stable node"),
])
def test_classify_hand_made_matrices(J, kind):
  assert dy.STABILITY[int(dy.classify(jnp.asarray(J, dtype=float)))] == kind


def test_assumption_4_1_implies_hurwitz_for_every_E():
  r = np.random.default_rng(5)
  p = dy.Params(c=r.uniform(0.1, 2, 20000), E=0.5, lam=r.uniform(0, 2, 20000),
                k=r.uniform(0, 10, 20000), alpha=r.uniform(-20, 2, 20000))
  held = np.asarray(dy.assumption_4_1(p))
  assert held.sum() > 1000
  Es = np.concatenate([np.geomspace(1e-3, 1, 30), r.uniform(0, 1, 10)])
  for q in per_point(jax.tree.map(lambda a: np.broadcast_to(a, held.shape)[held][:200], p)):
    on_e = q.replace(E=jnp.asarray(Es))
    eig = np.linalg.eigvals(np.asarray(dy.paper_jacobian(on_e)))
    assert np.all(eig.real < 0)


def test_exact_region_vs_assumption_4_1():
  p = dy.Params(c=1.0, lam=0.5)
  ks, alphas = jnp.linspace(0.05, 20.0, 80), jnp.linspace(-15.0, 1.0, 81) + 1e-3
  cmp, counts = dy.compare_regions(p, ks, alphas, jnp.geomspace(1e-4, 1.0, 100))
  assert counts["exact_vs_numerical"] == 0  # closed form agrees with the E-grid check
  assert counts["assumption_not_stable"] == 0  # Theorem 4.2 holds
  assert counts["exact_not_c"] > 0 and counts["exact_not_assumption"] == counts["exact_not_c"]
  # (c) only bites above k*; below it, (b) implies (c) and the assumption is exact.
  k_of = np.broadcast_to(np.asarray(ks)[:, None], cmp.exact.shape)
  assert np.all(k_of[np.asarray(cmp.exact & ~cmp.assumption)] > K_STAR)
  below = k_of < K_STAR
  np.testing.assert_array_equal(np.asarray(cmp.assumption)[below], np.asarray(cmp.exact)[below])
  # (c) is the vertex value of the trace's numerator -8cE^2 - kE + beta, not mis-scaled.
  E = np.linspace(-5, 5, 200001)
  for c, k, beta in [(1.0, 10.0, -1.5), (0.3, 2.0, 0.4)]:
    vertex = (k**2 + 32 * c * beta) / (32 * c)
    np.testing.assert_allclose((-8 * c * E**2 - k * E + beta).max(), vertex, rtol=1e-8)
  q = p.replace(k=10.0, alpha=-2.0)
  assert bool(dy.exact_stable_region(q)) and not bool(dy.assumption_4_1(q))
  assert {n: bool(v) for n, v in dy.assumption_4_1_parts(q).items()} == {
      "k>0": True, "a": True, "b": True, "c": False}


def controlled_np(z, c, E, lam, k, alpha):
  """Eq. 20 written out in numpy, independently of the JAX code. z: [..., 2]."""
  x, y = z[..., 0], z[..., 1]
  dx = c * y / x + c * E / (x - 1) - k * (x - 0.5)
  dy_ = c * np.log(x) + c * lam * np.log(y) - c * lam * np.log(E) - c * np.log(0.5)
  return np.stack([dx, dy_ + alpha * y / E - alpha], -1)


STARTS = np.array([[0.45, 0.55], [0.55, 0.45], [0.3, 0.8], [0.7, 0.2], [0.15, 0.02]])
KS = np.array([0.1, 1.0, 10.0])
P = dy.Params(c=1.0, E=0.5, lam=0.5, k=0.0, alpha=-2.0)


@pytest.fixture(scope="module")
def trajectories():
  with jax.enable_x64(True):
    return dtraj.simulate(dy.controlled_field, jnp.asarray(STARTS), jnp.asarray(KS), P, 20.0,
               n_save=201, rtol=1e-10, atol=1e-12)


def test_trajectories_near_goal_converge(trajectories):
  assert all(bool(dy.assumption_4_1(P.replace(k=k))) for k in KS[:2])
  near = trajectories.distance[:, :2]  # starts 0.07 from z*
  assert np.all(np.asarray(near[..., 0]) > 0.05)
  assert np.all(np.asarray(near[..., -1]) < 1e-8)
  assert not np.any(np.asarray(trajectories.failed))


def test_leaving_the_domain_is_flagged_not_raised(trajectories):
  left = np.asarray(trajectories.left_domain)
  assert np.all(left[:, 4]) and not np.any(left[:, :4])  # (0.15, 0.02): y -> 0 in finite time
  zs = np.asarray(trajectories.zs[:, 4])
  assert np.all(np.isnan(zs[:, -1])) and np.all(np.isfinite(zs[:, 0]))


def test_diffrax_matches_fine_rk4(trajectories):
  dt, steps_per_save = 1e-3, 100  # saves are every 0.1
  z = np.broadcast_to(STARTS[:4], (len(KS), 4, 2)).copy()
  kk = KS[:, None]
  f = lambda z: controlled_np(z, 1.0, 0.5, 0.5, kk, -2.0)
  ref = [z.copy()]
  for _ in range(200):
    for _ in range(steps_per_save):
      a = f(z)
      b = f(z + dt / 2 * a)
      c = f(z + dt / 2 * b)
      z = z + dt / 6 * (a + 2 * b + 2 * c + f(z + dt * c))
    ref.append(z.copy())
  ref = np.stack(ref, axis=2)  # [K, B, T, 2]
  np.testing.assert_allclose(trajectories.zs[:, :4], ref, atol=1e-8)


def load_experiment():
  spec = importlib.util.spec_from_file_location("experiments_dynamics",
                                                ROOT / "experiments" / "dynamics.py")
  module = importlib.util.module_from_spec(spec)
  sys.modules[spec.name] = module  # dataclasses look their module up here
  spec.loader.exec_module(module)
  return module


def test_experiment_writes_pngs_and_refuses_to_overwrite(tmp_path, capsys):
  exp = load_experiment()
  cfg = exp.Config(out=tmp_path / "out", ks=(0.0, 1.0), starts=((0.3, 0.4), (0.7, 0.6)),
                   t1=1.0, n_save=11, stream_grid=9, map_size=4, map_n_E=3, dpi=30)
  paths = exp.main(cfg)
  assert sorted(p.name for p in paths) == sorted(exp.OUTPUTS)
  for path in paths:
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
  table = capsys.readouterr().out
  assert "stable node" in table and "saddle" in table
  before = paths[0].stat().st_mtime_ns
  with pytest.raises(FileExistsError, match="--force"):
    exp.main(cfg)
  from cgail_jax.host import cli  # the scripts' own error handling: one line on stderr, exit 2

  assert cli.guarded(lambda: exp.main(cfg)) == 2
  err = capsys.readouterr().err
  assert err.count("\n") == 1 and err.startswith("error: ") and "--force" in err
  assert paths[0].stat().st_mtime_ns == before
  assert exp._checked_outputs(exp.Config(out=cfg.out, force=True)) == paths
  with pytest.raises(ValueError, match="--E"):
    exp._checked_outputs(exp.Config(out=tmp_path / "new", E=1.5))
