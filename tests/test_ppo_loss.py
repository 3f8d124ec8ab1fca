"""The PPO loss against values worked out by hand for a tiny batch."""

import math
from types import SimpleNamespace

import jax.numpy as jnp
import numpy as np

from cgail_jax.ppo import PPOHParams, ppo_loss


def fake_actor_critic():
  """Mean = params["mu"] everywhere, log std = params["log_std"], V = params["v"]."""
  policy = SimpleNamespace(action_squash="clip", apply=lambda p, obs: (
      jnp.full((obs.shape[0], 1), p["mu"]), jnp.full((obs.shape[0], 1), p["log_std"])))
  value = SimpleNamespace(apply=lambda p, obs: jnp.full((obs.shape[0],), p["v"]))
  return SimpleNamespace(policy=policy, value=value)


def test_ppo_loss_by_hand():
  params = {"policy": {"mu": 0.0, "log_std": 0.0}, "value": {"v": 1.0}}
  obs = jnp.zeros((2, 3))
  raw_action = jnp.array([[0.0], [1.0]])
  log_n = lambda a: -0.5 * a * a - 0.5 * math.log(2 * math.pi)
  # ratios exp(log_prob - old_log_prob): 1.5 for sample 0 (clipped to 1.2), 0.5 for sample 1.
  old_log_prob = jnp.array([log_n(0.0) - math.log(1.5), log_n(1.0) - math.log(0.5)])
  advantages = jnp.array([2.0, -1.0])
  targets = jnp.array([3.0, 0.0])
  hp = PPOHParams(clip_eps=0.2, value_cost=0.5, entropy_cost=0.1)
  loss, m = ppo_loss(params, fake_actor_critic(), obs, raw_action, old_log_prob,
                     advantages, targets, hp)
  # surrogate: min(1.5*2, 1.2*2) = 2.4; min(0.5*-1, 0.8*-1) = -0.8 -> policy loss -(2.4-0.8)/2
  policy_loss = -(2.4 - 0.8) / 2
  value_loss = 0.5 * ((1 - 3) ** 2 + (1 - 0) ** 2) / 2
  entropy = 0.5 * (1 + math.log(2 * math.pi))
  np.testing.assert_allclose(m["ppo/policy_loss"], policy_loss, rtol=1e-5)
  np.testing.assert_allclose(m["ppo/value_loss"], value_loss, rtol=1e-5)
  np.testing.assert_allclose(m["ppo/entropy"], entropy, rtol=1e-5)
  np.testing.assert_allclose(m["ppo/clip_fraction"], 1.0)
  np.testing.assert_allclose(loss, policy_loss + 0.5 * value_loss - 0.1 * entropy, rtol=1e-5)


def test_ppo_loss_finite_when_the_log_ratio_is_extreme():
  """A sample whose log-density moved by 150 either way (a shrunken std) keeps the loss,
  approx_kl and the gradient finite; without the clamp exp gives 0 (approx_kl = inf from
  log 0) or inf (NaN gradient)."""
  import jax
  from cgail_jax.ppo import losses
  params = {"policy": {"mu": 0.0, "log_std": 0.0}, "value": {"v": 0.0}}
  obs = jnp.zeros((3, 3))
  raw_action = jnp.zeros((3, 1))
  log_n0 = -0.5 * math.log(2 * math.pi)
  old_log_prob = jnp.array([log_n0 + 150.0, log_n0 - 150.0, log_n0])  # log ratio -150, 150, 0
  hp = PPOHParams(clip_eps=0.2, value_cost=0.5, entropy_cost=0.0)
  for advantages in (jnp.array([1.0, -1.0, 1.0]), jnp.array([-1.0, 1.0, -1.0])):
    grads, m = jax.grad(ppo_loss, has_aux=True)(
        params, fake_actor_critic(), obs, raw_action, old_log_prob, advantages,
        jnp.zeros(3), hp)
    assert all(np.isfinite(np.asarray(v)).all() for v in m.values()), m
    assert all(np.isfinite(np.asarray(g)).all() for g in jax.tree.leaves(grads)), grads
  limit = losses.LOG_RATIO_LIMIT
  expected_kl = ((math.exp(-limit) - 1 + limit) + (math.exp(limit) - 1 - limit)) / 3
  np.testing.assert_allclose(m["ppo/approx_kl"], expected_kl, rtol=1e-5)


def test_tanh_entropy_is_brax_normal_tanh_entropy_at_the_same_noise():
  """brax's PPO entropy bonus: the Gaussian's entropy plus the tanh log-det-Jacobian at one
  sample ``normal(key, loc.shape) * scale + loc`` (``NormalTanhDistribution.entropy``); ours
  is that at the same noise, with the std softplus(x) + 0.001 as brax's."""
  import jax
  from brax.training import distribution

  from cgail_jax import networks
  logits = jax.random.normal(jax.random.PRNGKey(0), (5, 4, 6)) * 2.0  # [T, B, 2 * act]
  key = jax.random.PRNGKey(1)
  theirs = distribution.NormalTanhDistribution(event_size=3).entropy(logits, key)
  mean, pre_std = jnp.split(logits, 2, axis=-1)
  log_std = jnp.log(jax.nn.softplus(pre_std) + networks.MIN_STD)
  noise = jax.random.normal(key, mean.shape)
  ours = networks.policy_entropy(mean, log_std, noise, "tanh")
  np.testing.assert_allclose(ours, theirs, rtol=1e-5, atol=1e-5)
