"""The tanh-squashed policy (``action_squash="tanh"``): its env-space density against
quadrature and the change of variables, its entropy estimate against quadrature, "clip"
leaving PPO's loss and gradient bit-identical to the formula before the option, PPO
learning the point-mass probe, BC recovering a tanh-Gaussian expert, and the squash
surviving an expert's round trip."""

import dataclasses
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cgail_jax import envs, evaluation, networks
from cgail_jax.data import demos, experts
from cgail_jax import recipes
from cgail_jax import checkpoint
from cgail_jax import generator_control as gc
from cgail_jax.baselines import BC, BCConfig, BCHParams
from cgail_jax.envs.probe import PointMass
from cgail_jax.normalization import RunningStats
from cgail_jax.ppo import PPO, PPOConfig, PPOHParams, losses, ppo_loss
from cgail_jax.step import scan_steps

from conftest import linear_bc_coefficients


def squashed_density(a, mean, std):
  """p(a) of a = tanh(x), x ~ N(mean, std^2), in float64 numpy: the reference."""
  x = np.arctanh(a)
  return np.exp(-0.5 * ((x - mean) / std) ** 2) / (std * np.sqrt(2 * np.pi)) / (1 - a * a)


def trapezoid(y, x):
  return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


# --- densities -------------------------------------------------------------------------------

@pytest.mark.parametrize("mean,std", [(0.3, 0.8), (-1.0, 0.5), (0.0, 1.5)])
def test_tanh_density_integrates_to_one_and_is_the_change_of_variables(mean, std):
  # a grid in (-1, 1) that is dense where tanh bends; the quadrature uses only a and p(a)
  a = np.tanh(np.linspace(-6.0, 6.0, 40_001))
  a32 = jnp.asarray(a[:, None], jnp.float32)
  full = lambda v: jnp.full_like(a32, v)
  log_p = networks.env_log_prob(full(mean), full(math.log(std)), a32, "tanh")
  p = np.exp(np.asarray(log_p, np.float64))
  a_used = np.asarray(a32[:, 0], np.float64)  # float32 a: where the density was taken
  np.testing.assert_allclose(trapezoid(p, a_used), 1.0, atol=2e-3)
  inner = np.abs(a_used) < 0.999
  np.testing.assert_allclose(p[inner], squashed_density(a_used[inner], mean, std),
                             rtol=2e-4)
  # change of variables at samples: log p(tanh x) + log|d tanh/dx| = log N(x)
  x = jnp.asarray(np.random.default_rng(0).normal(mean, std, (1000, 1)), jnp.float32)
  lhs = (networks.env_log_prob(full(mean)[:1000], full(math.log(std))[:1000],
                               jnp.tanh(x), "tanh") + networks.tanh_log_det(x))
  rhs = networks.gaussian_log_prob(full(mean)[:1000], full(math.log(std))[:1000], x)
  np.testing.assert_allclose(lhs, rhs, atol=2e-3)


def test_tanh_log_det_is_stable_and_the_boundary_is_finite():
  x = jnp.array([[-40.0], [-3.0], [0.0], [0.5], [3.0], [40.0]])
  naive = np.log(1.0 - np.tanh(np.asarray(x[1:-1], np.float64)) ** 2)[:, 0]
  got = np.asarray(networks.tanh_log_det(x))
  np.testing.assert_allclose(got[1:-1], naive, rtol=1e-5, atol=1e-6)
  np.testing.assert_allclose(got[[0, -1]], 2 * (math.log(2) - 40.0), rtol=1e-6)
  # demo actions of a clip expert can be exactly +-1
  edge = networks.env_log_prob(jnp.zeros((2, 1)), jnp.zeros((2, 1)),
                               jnp.array([[1.0], [-1.0]]), "tanh")
  assert np.all(np.isfinite(edge))


def test_tanh_entropy_estimate_matches_quadrature_and_its_gradient():
  mean = jnp.array([0.5, -1.2])
  log_std = jnp.log(jnp.array([0.7, 0.4]))
  # reference: -int p log p over (-1, 1), one dimension at a time (the entropy of a
  # product is the sum), and its derivative in the mean by central differences
  a = np.tanh(np.linspace(-7.0, 7.0, 200_001))

  def exact(m, s):
    p = squashed_density(a, m, s)
    return -trapezoid(p * np.log(np.maximum(p, 1e-300)), a)

  stds = np.exp(np.asarray(log_std, np.float64))
  true = sum(exact(m, s) for m, s in zip(np.asarray(mean, np.float64), stds))
  h = 1e-3
  true_grad = [(exact(m + h, s) - exact(m - h, s)) / (2 * h)
               for m, s in zip(np.asarray(mean, np.float64), stds)]

  n = 200_000
  noise = jax.random.normal(jax.random.PRNGKey(0), (n, 2))
  estimate = lambda m: jnp.mean(networks.policy_entropy(
      jnp.broadcast_to(m, (n, 2)), jnp.broadcast_to(log_std, (n, 2)), noise, "tanh"))
  value, grad = jax.value_and_grad(estimate)(mean)
  np.testing.assert_allclose(value, true, atol=5e-3)
  np.testing.assert_allclose(grad, true_grad, atol=1e-2)
  assert np.all(np.sign(grad) == -np.sign(mean))  # pulls |mean| towards tanh's linear range
  # "clip" is the Gaussian's, noise or not
  np.testing.assert_array_equal(networks.policy_entropy(mean, log_std, None, "clip"),
                                networks.gaussian_entropy(log_std))
  with pytest.raises(ValueError, match="needs standard normal noise"):
    networks.policy_entropy(mean, log_std, None, "tanh")


# --- PPO -------------------------------------------------------------------------------------

def old_ppo_loss(params, actor_critic, obs, raw_action, old_log_prob, advantages, targets,
                 hparams):
  """ppo_loss as it was before action_squash (without the policy_term hook, unused here),
  with the log-ratio clamp added since."""
  mean, log_std = actor_critic.policy.apply(params["policy"], obs)
  log_prob = networks.gaussian_log_prob(mean, log_std, raw_action)
  log_ratio = jnp.clip(log_prob - old_log_prob, -losses.LOG_RATIO_LIMIT, losses.LOG_RATIO_LIMIT)
  ratio = jnp.exp(log_ratio)
  clipped = jnp.clip(ratio, 1.0 - hparams.clip_eps, 1.0 + hparams.clip_eps)
  policy_loss = -jnp.mean(jnp.minimum(ratio * advantages, clipped * advantages))
  values = actor_critic.value.apply(params["value"], obs)
  value_loss = 0.5 * jnp.mean((values - targets) ** 2)
  entropy = jnp.mean(networks.gaussian_entropy(log_std))
  loss = policy_loss + hparams.value_cost * value_loss - hparams.entropy_cost * entropy
  metrics = {
      "ppo/policy_loss": policy_loss,
      "ppo/value_loss": value_loss,
      "ppo/entropy": entropy,
      "ppo/approx_kl": jnp.mean((ratio - 1.0) - log_ratio),
      "ppo/clip_fraction": jnp.mean(jnp.abs(ratio - 1.0) > hparams.clip_eps),
  }
  return loss, metrics


def minibatch(n=64, act=2, seed=0):
  r = np.random.default_rng(seed)
  f = lambda *s: jnp.asarray(r.normal(size=s), jnp.float32)
  return dict(obs=f(n, 3), raw_action=f(n, act) * 2.0, old_log_prob=f(n) - 2.0,
              advantages=f(n), targets=f(n))


@pytest.mark.parametrize("std_mode", networks.STD_MODES)
def test_clip_leaves_ppo_loss_and_gradient_bit_identical(std_mode):
  ac = networks.make_actor_critic(2, (8,), (8,), std_mode=std_mode)
  assert ac.policy.action_squash == "clip"
  params = ac.init(jax.random.PRNGKey(0), 3)
  batch = minibatch()
  hp = PPOHParams().as_arrays()
  new = lambda p: ppo_loss(p, ac, hparams=hp, **batch)
  old = lambda p: old_ppo_loss(p, ac, hparams=hp, **batch)
  grad = lambda f: jax.jit(jax.grad(f, has_aux=True))
  (g_new, m_new), (g_old, m_old) = grad(new)(params), grad(old)(params)
  jax.tree.map(np.testing.assert_array_equal, (g_new, m_new), (g_old, m_old))
  # the same program, op for op
  assert str(jax.make_jaxpr(new)(params)) == str(jax.make_jaxpr(old)(params))


def test_tanh_ppo_loss_entropy_and_generator_term_are_env_space():
  ac = networks.make_actor_critic(2, (8,), (8,), action_squash="tanh")
  params = ac.init(jax.random.PRNGKey(0), 3)
  batch = minibatch()
  noise = jax.random.normal(jax.random.PRNGKey(1), (64, 2))
  seen = {}

  def term(log_prob, old_log_prob, data):
    seen["log_prob"], seen["old"] = log_prob, old_log_prob
    return jnp.zeros(()), {}

  hp = PPOHParams().as_arrays()
  _, m = ppo_loss(params, ac, hparams=hp, policy_term=term, term_data=jnp.zeros(64),
                  entropy_noise=noise, **batch)
  mean, log_std = ac.policy.apply(params["policy"], batch["obs"])
  np.testing.assert_allclose(m["ppo/entropy"], jnp.mean(networks.gaussian_entropy(log_std)
      + networks.tanh_log_det(mean + jnp.exp(log_std) * noise)), rtol=1e-6)
  # the term sees log pi of the env action tanh(raw), and the ratio is unchanged
  env = networks.env_log_prob(mean, log_std, jnp.tanh(batch["raw_action"]), "tanh")
  # (where float32 tanh(raw) still resolves 1 - a^2: the term's value is the exact one)
  inner = np.all(np.abs(batch["raw_action"]) < 2.5, axis=-1)
  np.testing.assert_allclose(seen["log_prob"][inner], env[inner], atol=2e-3)
  raw = networks.gaussian_log_prob(mean, log_std, batch["raw_action"])
  np.testing.assert_allclose(seen["log_prob"] - seen["old"], raw - batch["old_log_prob"],
                             atol=1e-4)
  with pytest.raises(ValueError, match="needs standard normal noise"):
    ppo_loss(params, ac, hparams=hp, **batch)


def test_ppo_with_tanh_learns_point_mass():
  episode = 50
  cfg = PPOConfig(num_envs=64, unroll_length=10, num_unrolls=2, num_minibatches=4,
                  num_epochs=4, policy_hidden=(32, 32), value_hidden=(64, 64),
                  action_squash="tanh")
  raw = PointMass()
  ppo = PPO.create(cfg, envs.wrap_for_training(raw, episode), raw.action_size)
  assert ppo.actor_critic.policy.action_squash == "tanh"
  hp = PPOHParams(learning_rate=1e-3, entropy_cost=1e-3, discount=0.95).as_arrays()
  chunk = jax.jit(scan_steps(ppo.train_step, 15))
  state = jax.jit(ppo.init, static_argnums=1)(jax.random.PRNGKey(0), raw.observation_size)
  key = jax.random.PRNGKey(1)
  for _ in range(2):  # 30 iterations, 38,400 env steps, as test_ppo_learning's clip run
    key, k = jax.random.split(key)
    state, metrics = chunk(hp, state, k)
  assert np.all(np.isfinite(metrics["ppo/entropy"]))

  @jax.jit
  def returns(state, key):
    policy = evaluation.gaussian_policy_fn(ppo.actor_critic, state.params["policy"],
                                           state.obs_stats)
    out = evaluation.rollout_episodes(raw, policy, key, 256, episode)
    return out["return"].mean(), jnp.max(jnp.abs(out["action"]))

  trained, max_action = returns(state, jax.random.PRNGKey(2))
  expert = float(jax.jit(lambda k: evaluation.evaluate(
      raw, lambda o, _: raw.expert_action(o), k, 256, episode)[0].mean())(
          jax.random.PRNGKey(2)))
  assert float(max_action) < 1.0  # tanh(mean): strictly inside the box
  # random about 20, optimal about 49
  assert float(trained) > expert - 2.0, (float(trained), expert)


def test_action_squash_is_validated_and_carried():
  with pytest.raises(ValueError, match="action_squash must be one of"):
    PPOConfig(action_squash="sigmoid").validate()
  with pytest.raises(ValueError, match="action_squash must be one of"):
    BCConfig(action_squash="sigmoid").validate()
  bc_cfg = BCConfig.from_ppo(PPOConfig(action_squash="tanh"))
  assert bc_cfg.action_squash == "tanh"
  assert BC.create(bc_cfg, 2).policy.action_squash == "tanh"
  from ppo_throughput import variant_config
  cfg = variant_config(PPOConfig(), "softplus+tanh+epoch-gae")
  assert (cfg.policy_std, cfg.action_squash, cfg.advantages_per_epoch) == \
      ("softplus", "tanh", True)
  cfg = variant_config(cfg, "vector")
  assert (cfg.policy_std, cfg.action_squash, cfg.advantages_per_epoch) == \
      ("vector", "clip", False)
  cfg = variant_config(PPOConfig(), "softplus+tanh+mb-gae+trunc-mask+adam-eps8")
  assert (cfg.advantages_per_minibatch, cfg.truncation, cfg.adam_eps) == (True, "mask", 1e-8)
  assert variant_config(cfg, "softplus+lookahead").advantage_estimator == "lookahead"
  assert variant_config(cfg, "softplus").adam_eps == PPOConfig().adam_eps
  with pytest.raises(SystemExit, match="unknown option 'sigmoid'"):
    variant_config(PPOConfig(), "vector+sigmoid")
  with pytest.raises(SystemExit, match="exclude each other"):
    variant_config(PPOConfig(), "softplus+epoch-gae+mb-gae")
  assert variant_config(PPOConfig(), "softplus+no-obs-clip").obs_clip is None
  assert variant_config(PPOConfig(), "softplus").obs_clip == 10.0


def test_ppo_benchmark_times_both_from_the_first_chunks_evaluation_to_the_last():
  """steady_rate: the steps after the first point over the time after it, so the first
  chunk (compilation) is out for ours and brax's alike."""
  from ppo_throughput import steady_rate
  curve = [(100.0, 0.0), (300.0, 0.0), (500.0, 0.0)]
  assert steady_rate(curve, [50.0, 52.0, 54.0]) == pytest.approx(100.0)
  assert np.isnan(steady_rate(curve[:1], [50.0]))


# --- BC, the expert density, experts ---------------------------------------------------------

def test_bc_recovers_a_tanh_gaussian_expert():
  """a = tanh(W x + b + sigma eps): BC (linear mean, tanh) must find W, b and sigma, as
  least squares on atanh(a) does; the deterministic action is tanh of the mean."""
  w = np.array([[0.8, -0.4, 0.3], [0.1, 0.6, -0.9]])
  b = np.array([0.5, -0.3])
  sigma = np.array([0.2, 0.1])
  rng = np.random.RandomState(0)
  x = rng.randn(4096, 3)
  a = np.tanh(x @ w.T + b + sigma * rng.randn(4096, 2))
  n = len(x)
  data = demos.ExpertData(obs=jnp.asarray(x, jnp.float32), action=jnp.asarray(a, jnp.float32),
                          next_obs=jnp.asarray(x, jnp.float32), done=jnp.zeros((n,)),
                          trajectory_returns=jnp.zeros((1,)))
  bc = BC.create(BCConfig(batch_size=512, policy_hidden=(), action_squash="tanh"), 2)
  train = jax.jit(bc.train_steps, static_argnames="num_steps")
  state = bc.init(jax.random.PRNGKey(0), data)
  for i, lr in enumerate((3e-2, 3e-3)):
    hp = BCHParams(learning_rate=lr, entropy_weight=0.0).as_arrays()
    state, _ = train(hp, state, jax.random.PRNGKey(1 + i), data, num_steps=600)

  p = state.params["params"]
  w_bc, b_bc = linear_bc_coefficients(state)
  np.testing.assert_allclose(w_bc, w, atol=3e-2)
  np.testing.assert_allclose(b_bc, b, atol=3e-2)
  np.testing.assert_allclose(np.exp(np.asarray(p["log_std"])), sigma, rtol=0.1)
  obs = data.obs[:16]
  np.testing.assert_allclose(bc.mean_action(state, obs), np.tanh(x[:16] @ w_bc.T + b_bc),
                             atol=1e-5)

  # the expert density of the generator's controller: env-space on env actions, and the
  # same value from the raw sample
  density = gc.ExpertDensity(state.params, state.obs_stats, bc.policy)
  raw = jnp.asarray(rng.randn(16, 2), jnp.float32)
  np.testing.assert_allclose(density.log_prob_of_sample(obs, raw),
                             density.log_prob(obs, jnp.tanh(raw)), atol=2e-3)


def test_expert_round_trip_keeps_tanh_and_old_experts_load_as_clip(tmp_path):
  config = dataclasses.replace(recipes.EXPERT["pointmass"].config, action_squash="tanh")
  ac = networks.make_actor_critic(2, config.policy_hidden, action_squash="tanh")
  params = ac.policy.init(jax.random.PRNGKey(3), jnp.zeros((1, 2)))
  params = jax.tree.map(lambda v: v * 30.0, params)  # a mean well outside [-1, 1]
  stats = RunningStats.create(2).update(jax.random.normal(jax.random.PRNGKey(4), (10, 2)))
  experts.save(tmp_path / "e", "pointmass", config, params, stats, {"note": "test"})
  loaded = experts.load("pointmass", tmp_path / "e")
  assert loaded.info["action_squash"] == "tanh"
  assert loaded.actor_critic.policy.action_squash == "tanh"
  obs = jax.random.normal(jax.random.PRNGKey(5), (6, 2))
  mean, _ = ac.policy.apply(params, stats.normalize(obs))
  assert float(jnp.max(jnp.abs(mean))) > 1.0
  np.testing.assert_array_equal(loaded.mean_action(obs), jnp.tanh(mean))

  meta_path = tmp_path / "e" / experts.EXPERT_JSON
  meta = json.loads(meta_path.read_text())
  del meta["action_squash"]  # as the shipped experts, written before the option
  meta_path.write_text(json.dumps(meta))
  old = experts.load("pointmass", tmp_path / "e")
  assert old.actor_critic.policy.action_squash == "clip"
  np.testing.assert_array_equal(old.mean_action(obs), jnp.clip(mean, -1.0, 1.0))
  meta_path.write_text(json.dumps(dict(meta, action_squash="sigmoid")))
  with pytest.raises(checkpoint.CheckpointError, match="action_squash 'sigmoid'"):
    experts.load("pointmass", tmp_path / "e")
