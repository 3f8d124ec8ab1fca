"""GAE against a plain Python loop and a hand-worked case."""

import jax.numpy as jnp
import numpy as np

from cgail_jax.ppo import gae


def reference_gae(r, v, v_next, term, done, gamma, lam):
  T, B = r.shape
  adv = np.zeros((T, B))
  for b in range(B):
    running = 0.0
    for t in reversed(range(T)):
      delta = r[t, b] + gamma * (1 - term[t, b]) * v_next[t, b] - v[t, b]
      running = delta + gamma * lam * (1 - done[t, b]) * running
      adv[t, b] = running
  return adv


def test_gae_matches_python_loop_with_truncation_and_termination():
  rng = np.random.default_rng(0)
  T, B = 12, 5
  r, v, v_next = (rng.normal(size=(T, B)) for _ in range(3))
  term = (rng.random((T, B)) < 0.15).astype(np.float32)
  trunc = ((rng.random((T, B)) < 0.15) & (term == 0)).astype(np.float32)
  done = np.maximum(term, trunc)
  adv, targets = gae(*(jnp.asarray(x, jnp.float32) for x in (r, v, v_next, term, done)),
                     0.97, 0.9)
  expected = reference_gae(r, v, v_next, term, done, 0.97, 0.9)
  np.testing.assert_allclose(adv, expected, rtol=1e-5, atol=1e-5)
  np.testing.assert_allclose(targets, expected + v, rtol=1e-5, atol=1e-5)


def test_gae_hand_worked_truncation_bootstraps_and_termination_does_not():
  # T = 2, one env. Step 0 ends by truncation: bootstrap from V(s'_0) = 10 but do not carry
  # step 1's advantage back. Step 1 ends by termination: no bootstrap from V(s'_1) = 100.
  r = jnp.array([[1.0], [2.0]])
  v = jnp.array([[0.5], [0.25]])
  v_next = jnp.array([[10.0], [100.0]])
  term = jnp.array([[0.0], [1.0]])
  done = jnp.array([[1.0], [1.0]])
  adv, _ = gae(r, v, v_next, term, done, 0.9, 0.8)
  np.testing.assert_allclose(adv[:, 0], [1.0 + 0.9 * 10.0 - 0.5, 2.0 - 0.25], rtol=1e-6)


def test_gae_lambda_one_no_done_is_discounted_return_minus_value():
  r = jnp.array([[1.0], [1.0], [1.0]])
  v = jnp.zeros((3, 1))
  v_next = jnp.array([[0.0], [0.0], [5.0]])
  zeros = jnp.zeros((3, 1))
  adv, _ = gae(r, v, v_next, zeros, zeros, 0.5, 1.0)
  # A_0 = 1 + 0.5 + 0.25 + 0.125 * 5
  np.testing.assert_allclose(adv[0, 0], 1.0 + 0.5 + 0.25 + 0.125 * 5.0, rtol=1e-6)


def test_gae_mask_drops_the_td_error_of_masked_steps():
  """brax's time-limit handling: a masked step's delta is 0, so its advantage is 0, its
  target is V(s_t), and the steps before it see nothing beyond (done cuts the trace)."""
  rng = np.random.default_rng(1)
  T, B = 10, 4
  r, v, v_next = (rng.normal(size=(T, B)) for _ in range(3))
  term = (rng.random((T, B)) < 0.15).astype(np.float32)
  trunc = ((rng.random((T, B)) < 0.2) & (term == 0)).astype(np.float32)
  trunc[3, 0] = 1.0
  term[3, 0] = 0.0
  done = np.maximum(term, trunc)
  adv, targets = gae(*(jnp.asarray(x, jnp.float32) for x in (r, v, v_next, term, done)),
                     0.97, 0.9, jnp.asarray(1.0 - trunc, jnp.float32))
  # the loop with delta * (1 - truncation)
  expected = np.zeros((T, B))
  for b in range(B):
    running = 0.0
    for t in reversed(range(T)):
      delta = (r[t, b] + 0.97 * (1 - term[t, b]) * v_next[t, b] - v[t, b]) * (1 - trunc[t, b])
      running = delta + 0.97 * 0.9 * (1 - done[t, b]) * running
      expected[t, b] = running
  np.testing.assert_allclose(adv, expected, rtol=1e-5, atol=1e-5)
  assert float(adv[3, 0]) == 0.0
  np.testing.assert_allclose(targets[3, 0], v[3, 0], rtol=1e-6)
  unmasked, _ = gae(*(jnp.asarray(x, jnp.float32) for x in (r, v, v_next, term, done)),
                    0.97, 0.9)
  assert float(jnp.max(jnp.abs(unmasked - adv))) > 0.1


def test_masked_gae_and_lookahead_advantages_equal_brax_compute_gae():
  """On segments where V(s'_t) = V(s_{t+1}) (no reset inside), ``truncation="mask"`` and
  ``advantage_estimator="lookahead"`` are brax's PPO targets and advantages, to float."""
  from brax.training.agents.ppo.losses import compute_gae

  from cgail_jax.ppo import lookahead_advantages
  rng = np.random.default_rng(2)
  T, B = 9, 6
  r = rng.normal(size=(T, B))
  v_all = rng.normal(size=(T + 1, B))
  v, v_next = v_all[:-1], v_all[1:]
  term = (rng.random((T, B)) < 0.15).astype(np.float32)
  trunc = ((rng.random((T, B)) < 0.15) & (term == 0)).astype(np.float32)
  done = np.maximum(term, trunc)
  f32 = lambda x: jnp.asarray(x, jnp.float32)
  args = tuple(f32(x) for x in (r, v, v_next, term, done))
  mask = f32(1.0 - trunc)
  _, targets = gae(*args, 0.97, 0.9, mask)
  adv = lookahead_advantages(*args, targets, 0.97, mask)
  vs, brax_adv = compute_gae(truncation=f32(trunc), termination=f32(term), rewards=f32(r),
                             values=f32(v), bootstrap_value=f32(v_all[-1]), lambda_=0.9,
                             discount=0.97)
  np.testing.assert_allclose(targets, vs, rtol=1e-5, atol=1e-5)
  np.testing.assert_allclose(adv, brax_adv, rtol=1e-5, atol=1e-5)
  gae_adv, _ = gae(*args, 0.97, 0.9, mask)
  assert float(jnp.max(jnp.abs(gae_adv - adv))) > 0.05  # the two estimators differ
