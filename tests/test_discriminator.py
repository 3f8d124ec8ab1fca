"""The controlled discriminator loss (eq. 31) and the generator's rewards."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cgail_jax.discriminator import (Batch, Discriminator, controlled_loss, d_cap,
                                     gail_reward)
from cgail_jax.normalization import RunningStats


def loss_of_d(d_expert, d_policy, k):
  """The loss as a function of the D values themselves (logit = log D - log(1 - D))."""
  logit = lambda d: jnp.log(d) - jnp.log1p(-d)
  return controlled_loss(logit(d_expert), logit(d_policy), k)[0]


@pytest.mark.parametrize("k", [0.0, 0.1, 1.0, 10.0])
def test_gradient_in_d_is_bce_plus_k_times_d_minus_half(k):
  rng = np.random.default_rng(1)
  d_e = jnp.asarray(rng.uniform(0.05, 0.95, 7))
  d_p = jnp.asarray(rng.uniform(0.05, 0.95, 5))
  g_e, g_p = jax.grad(loss_of_d, argnums=(0, 1))(d_e, d_p, k)
  # BCE = mean_E[-log D] + mean_P[-log(1 - D)]; each sample's share is 1/N of its batch.
  np.testing.assert_allclose(g_e, (-1.0 / d_e + k * (d_e - 0.5)) / 7, rtol=1e-5)
  np.testing.assert_allclose(g_p, (1.0 / (1.0 - d_p) + k * (d_p - 0.5)) / 5, rtol=1e-5)


def test_k_zero_is_gail_exactly():
  rng = np.random.default_rng(2)
  le, lp = (jnp.asarray(rng.normal(size=n), jnp.float32) for n in (6, 4))
  loss, m = controlled_loss(le, lp, 0.0)
  gail = jnp.mean(-jax.nn.log_sigmoid(le)) + jnp.mean(-jax.nn.log_sigmoid(-lp))
  assert float(loss) == float(gail)
  assert float(m["disc/control"]) == 0.0


def test_controller_equals_paper_terms_up_to_a_constant():
  """-(-k/2 D^2 + k/2 D) on both batches = k/2 (D - 1/2)^2 - k/8 per batch."""
  rng = np.random.default_rng(3)
  le, lp = (jnp.asarray(rng.normal(size=n)) for n in (6, 4))
  k = 3.0
  de, dp = jax.nn.sigmoid(le), jax.nn.sigmoid(lp)
  paper = -(jnp.mean(-k / 2 * de**2 + k / 2 * de) + jnp.mean(-k / 2 * dp**2 + k / 2 * dp))
  _, m = controlled_loss(le, lp, k)
  np.testing.assert_allclose(m["disc/control"] - 2 * k / 8, paper, rtol=1e-5, atol=1e-6)


def test_metrics_on_a_known_batch():
  le = jnp.array([2.0, -1.0, 3.0, 0.5])   # 3 of 4 expert samples judged expert
  lp = jnp.array([-2.0, 1.0])             # 1 of 2 policy samples judged policy
  _, m = controlled_loss(le, lp, 1.0)
  np.testing.assert_allclose(m["disc/expert_acc"], 0.75)
  np.testing.assert_allclose(m["disc/policy_acc"], 0.5)
  np.testing.assert_allclose(m["disc/expert_D"], np.mean(1 / (1 + np.exp(-np.asarray(le)))),
                             rtol=1e-6)


def descend_free_logits(k, steps=4000, lr=0.5):
  """Free expert and policy logits (3 each, spread starts) after plain gradient descent on
  ``controlled_loss``: with nothing tying them together, each goes to its own minimiser."""
  le, lp = jnp.array([-2.0, 0.0, 3.0]), jnp.array([2.0, 0.0, -3.0])
  grad = jax.jit(jax.grad(lambda a, b: controlled_loss(a, b, k)[0], argnums=(0, 1)))
  for _ in range(steps):
    ge, gp = grad(le, lp)
    le, lp = le - lr * ge, lp - lr * gp
  return le, lp


@pytest.mark.parametrize("k", [3.0, 10.0])
def test_free_logits_stop_at_the_cap_for_k_above_two(k):
  le, lp = descend_free_logits(k)
  cap = 0.25 + np.sqrt(1 / 16 + 1 / k)  # the root of -1/D + k (D - 1/2) = 0, worked by hand
  np.testing.assert_allclose(jax.nn.sigmoid(le), cap, atol=1e-4)
  np.testing.assert_allclose(jax.nn.sigmoid(lp), 1 - cap, atol=1e-4)
  np.testing.assert_allclose(d_cap(k), cap, rtol=1e-6)
  _, m = controlled_loss(le, lp, k)
  assert float(m["disc/expert_at_cap"]) == float(m["disc/policy_at_cap"]) == 1.0
  # GAIL's reward of a policy sample held at the cap: the floor -log D*
  np.testing.assert_allclose(gail_reward(lp), -np.log(cap), atol=1e-3)
  if k == 10.0:
    np.testing.assert_allclose([cap, -np.log(cap)], [0.653, 0.426], atol=5e-4)


@pytest.mark.parametrize("k", [0.1, 1.0])
def test_free_logits_have_no_interior_optimum_for_k_up_to_two(k):
  # the gradient in D, -1/D + k (D - 1/2), is negative on all of (0, 1) for k <= 2: the
  # logits keep growing apart, D leaves every cap behind
  le, lp = descend_free_logits(k)
  assert np.all(np.asarray(le) > 5.0) and np.all(np.asarray(lp) < -5.0)
  d = np.linspace(0.01, 0.99, 99)
  assert np.all(-1 / d + k * (d - 0.5) < 0)
  assert np.isnan(float(d_cap(k)))
  _, m = controlled_loss(le, lp, k)
  assert float(m["disc/expert_at_cap"]) == float(m["disc/policy_at_cap"]) == 0.0


def test_diagnostics_on_fixed_logits_worked_by_hand():
  k = 10.0
  cap = 0.25 + np.sqrt(0.0625 + 0.1)
  logit = lambda d: float(np.log(d) - np.log1p(-d))
  # expert D: two at the cap, one 0.005 off it (in), one 0.02 off (out); policy D: one at
  # 1 - cap, three far from it
  d_e = np.array([cap, cap, cap + 0.005, cap - 0.02])
  d_p = np.array([1 - cap, 0.1, 0.2, 0.9])
  _, m = controlled_loss(jnp.array([logit(d) for d in d_e]),
                         jnp.array([logit(d) for d in d_p]), k)
  np.testing.assert_allclose(m["disc/expert_at_cap"], 0.75)
  np.testing.assert_allclose(m["disc/policy_at_cap"], 0.25)
  np.testing.assert_allclose(m["disc/expert_D_std"], np.std(d_e), rtol=1e-4)
  np.testing.assert_allclose(m["disc/policy_D_std"], np.std(d_p), rtol=1e-5)
  # the same D at k = 2: no cap, so no sample counts as held at one
  _, m2 = controlled_loss(jnp.array([logit(d) for d in d_e]),
                          jnp.array([logit(d) for d in d_p]), 2.0)
  assert float(m2["disc/expert_at_cap"]) == float(m2["disc/policy_at_cap"]) == 0.0


def test_gail_reward_is_minus_log_one_minus_d_and_increasing():
  logits = jnp.linspace(-6.0, 6.0, 41)
  r = gail_reward(logits)
  d = jax.nn.sigmoid(logits)
  np.testing.assert_allclose(r, -jnp.log1p(-d), rtol=1e-4, atol=1e-6)
  assert np.all(np.asarray(r) > 0) and np.all(np.diff(np.asarray(r)) > 0)


def test_airl_logit_is_shaped_reward_minus_log_pi_and_shaping_cancels_at_terminal():
  disc = Discriminator("airl", hidden=(8,))
  params = disc.init(jax.random.PRNGKey(0), 3, 2)
  stats = RunningStats.create(3)
  rng = np.random.default_rng(4)
  obs, nxt = (jnp.asarray(rng.normal(size=(5, 3)), jnp.float32) for _ in range(2))
  act = jnp.asarray(rng.uniform(-1, 1, (5, 2)), jnp.float32)
  log_pi = jnp.asarray(rng.normal(size=5), jnp.float32)
  live = Batch(obs, act, nxt, jnp.zeros(5), log_pi)
  f = disc.reward(params, stats, live, 0.9)
  np.testing.assert_allclose(disc.logits(params, stats, live, 0.9), f - log_pi, rtol=1e-5,
                             atol=1e-6)
  # at a terminal next state h(s') drops out: f does not depend on next_obs
  term = live._replace(terminal=jnp.ones(5))
  moved = term._replace(next_obs=nxt + 5.0)
  np.testing.assert_allclose(disc.reward(params, stats, term, 0.9),
                             disc.reward(params, stats, moved, 0.9), rtol=1e-6)
  # GAIL's reward is the softplus of its logit
  gail = Discriminator("gail", hidden=(8,))
  gp = gail.init(jax.random.PRNGKey(1), 3, 2)
  np.testing.assert_allclose(gail.reward(gp, stats, live, 0.9),
                             jax.nn.softplus(gail.logits(gp, stats, live, 0.9)), rtol=1e-6)


def test_unknown_discriminator_is_rejected():
  with pytest.raises(ValueError, match="unknown discriminator"):
    Discriminator("wgan")
