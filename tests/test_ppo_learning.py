"""PPO learns the point-mass probe task, and vmap over seeds equals solo runs."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cgail_jax import envs, evaluation
from cgail_jax.envs.probe import PointMass
from cgail_jax.ppo import PPO, PPOConfig, PPOHParams, scan_steps

EPISODE = 50
CONFIG = PPOConfig(num_envs=64, unroll_length=10, num_unrolls=2, num_minibatches=4,
                   num_epochs=4, policy_hidden=(32, 32), value_hidden=(64, 64))


@pytest.fixture(scope="module")
def setup():
  raw = PointMass()
  ppo = PPO.create(CONFIG, envs.wrap_for_training(raw, EPISODE), raw.action_size)
  init = jax.jit(ppo.init, static_argnums=1)
  chunk = jax.jit(scan_steps(ppo.train_step, 15))

  @jax.jit
  def eval_policy(state, key):
    policy = evaluation.gaussian_policy_fn(ppo.actor_critic, state.params["policy"],
                                           state.obs_stats)
    return evaluation.evaluate(raw, policy, key, 256, EPISODE)[0].mean()

  return raw, ppo, init, chunk, eval_policy


def test_ppo_learns_point_mass(setup):
  raw, ppo, init, chunk, eval_policy = setup
  hp = PPOHParams(learning_rate=1e-3, entropy_cost=1e-3, discount=0.95).as_arrays()
  state = init(jax.random.PRNGKey(0), raw.observation_size)
  key = jax.random.PRNGKey(1)
  for _ in range(2):  # 30 iterations, 38,400 env steps
    key, k = jax.random.split(key)
    state, _ = chunk(hp, state, k)
  trained = float(eval_policy(state, jax.random.PRNGKey(2)))
  random = float(jax.jit(lambda k: evaluation.evaluate(
      raw, evaluation.random_policy_fn(2), k, 256, EPISODE)[0].mean())(jax.random.PRNGKey(2)))
  expert = float(jax.jit(lambda k: evaluation.evaluate(
      raw, lambda o, _: raw.expert_action(o), k, 256, EPISODE)[0].mean())(jax.random.PRNGKey(2)))
  # random about 20, optimal about 49: PPO must get within 2 of optimal.
  assert random < 30.0
  assert trained > expert - 2.0, (trained, expert, random)


def test_vmap_over_seeds_equals_solo_runs(setup):
  raw, ppo, init, chunk, _ = setup
  seeds = jnp.arange(3)
  lrs = jnp.array([1e-3, 3e-4, 3e-3])
  hp = jax.vmap(lambda lr: PPOHParams(learning_rate=lr).as_arrays())(lrs)
  init_keys = jax.vmap(jax.random.PRNGKey)(seeds)
  run_keys = jax.vmap(lambda s: jax.random.PRNGKey(100 + s))(seeds)
  states = jax.vmap(init, in_axes=(0, None))(init_keys, raw.observation_size)
  batched, _ = jax.jit(jax.vmap(chunk))(hp, states, run_keys)
  for i in (0, 2):
    solo_state = init(init_keys[i], raw.observation_size)
    solo_hp = PPOHParams(learning_rate=lrs[i]).as_arrays()
    solo, _ = chunk(solo_hp, solo_state, run_keys[i])
    jax.tree.map(lambda b, s: np.testing.assert_allclose(b[i], s, rtol=1e-3, atol=1e-4),
                 batched.params, solo.params)


def one_iteration(episode=EPISODE, **overrides):
  """The parameters after one PPO iteration on the point mass (8 envs, 20 steps each)."""
  overrides = dict(dict(num_envs=8, num_minibatches=2), **overrides)
  cfg = dataclasses.replace(CONFIG, **overrides)
  raw = PointMass()
  ppo = PPO.create(cfg, envs.wrap_for_training(raw, episode), raw.action_size)
  state = ppo.init(jax.random.PRNGKey(0), raw.observation_size)
  state, _ = jax.jit(ppo.train_step)(PPOHParams().as_arrays(), state, jax.random.PRNGKey(1))
  return jax.tree.leaves(state.params)


def test_advantages_per_epoch_recomputes_with_the_current_values():
  """One epoch: the same update either way (the first epoch uses the initial values). Two
  epochs: the second epoch's advantages come from the updated value net, so the runs part."""

  for a, b in zip(one_iteration(num_epochs=1),
                  one_iteration(num_epochs=1, advantages_per_epoch=True)):
    np.testing.assert_array_equal(a, b)
  diffs = [float(jnp.max(jnp.abs(a - b))) for a, b in zip(
      one_iteration(num_epochs=2), one_iteration(num_epochs=2, advantages_per_epoch=True))]
  assert max(diffs) > 1e-6, diffs


def test_advantages_per_minibatch_recomputes_for_every_minibatch():
  """One minibatch of everything, one epoch: the same update as once per iteration (the
  order of rows differs, the mean gradient does not). Two minibatches: the second one's
  advantages come from the value net the first one updated, so the runs part."""
  for a, b in zip(one_iteration(num_epochs=1, num_minibatches=1),
                  one_iteration(num_epochs=1, num_minibatches=1,
                                advantages_per_minibatch=True)):
    np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-6)
  diffs = [float(jnp.max(jnp.abs(a - b))) for a, b in zip(
      one_iteration(num_epochs=1), one_iteration(num_epochs=1, advantages_per_minibatch=True))]
  assert max(diffs) > 1e-6, diffs


def test_truncation_mask_adam_eps_and_lookahead_change_the_update():
  """Episodes of 7 steps, so the 20-step rollout crosses time limits."""
  base = one_iteration(episode=7)
  for overrides in ({"truncation": "mask"}, {"adam_eps": 1e-8},
                    {"advantage_estimator": "lookahead"}):
    diffs = [float(jnp.max(jnp.abs(a - b)))
             for a, b in zip(base, one_iteration(episode=7, **overrides))]
    assert max(diffs) > 1e-7, (overrides, diffs)


def test_new_ppo_switches_are_validated():
  with pytest.raises(ValueError, match="exclude each other"):
    PPOConfig(advantages_per_epoch=True, advantages_per_minibatch=True).validate()
  with pytest.raises(ValueError, match="truncation must be one of bootstrap, mask"):
    PPOConfig(truncation="drop").validate()
  with pytest.raises(ValueError, match="advantage_estimator must be one of gae, lookahead"):
    PPOConfig(advantage_estimator="vtrace").validate()
  with pytest.raises(ValueError, match="adam_eps must be > 0"):
    PPOConfig(adam_eps=0.0).validate()


def test_obs_clip_none_normalises_as_brax_and_the_default_still_clips_at_10():
  from brax.training.acme import running_statistics, specs

  from cgail_jax.normalization import RunningStats
  rng = np.random.default_rng(0)
  batches = [rng.normal(1.0, 2.0, size=(40, 3)).astype(np.float32) for _ in range(3)]
  ours = RunningStats.create(3)
  theirs = running_statistics.init_state(specs.Array((3,), jnp.dtype("float32")))
  for b in batches:
    ours, theirs = ours.update(jnp.asarray(b)), running_statistics.update(theirs, jnp.asarray(b))
  x = jnp.asarray([[1.0, -40.0, 60.0], [0.5, 2.0, 3.0]])  # the first row lies beyond 10 std
  np.testing.assert_allclose(ours.normalize(x, None), running_statistics.normalize(x, theirs),
                             rtol=1e-5, atol=1e-6)
  expected = jnp.clip((x - ours.mean) / jnp.sqrt(ours.var + 1e-8), -10.0, 10.0)
  np.testing.assert_array_equal(ours.normalize(x), expected)
  assert float(jnp.max(jnp.abs(ours.normalize(x)))) == 10.0
  assert float(jnp.max(jnp.abs(ours.normalize(x, None)))) > 15.0


def test_obs_clip_reaches_the_rollout_policy_and_evaluation():
  raw = PointMass()
  ac = PPO.create(CONFIG, None, raw.action_size).actor_critic
  params = ac.init(jax.random.PRNGKey(0), raw.observation_size)["policy"]
  from cgail_jax.normalization import RunningStats
  stats = RunningStats(jnp.zeros(2), jnp.full(2, 1e-2), jnp.asarray(100.0))
  obs = jnp.asarray([[3.0, -2.0], [0.01, 0.02]])  # row 0: 30 and -20 std
  act = lambda clip: evaluation.gaussian_policy_fn(ac, params, stats, obs_clip=clip)(obs, None)
  np.testing.assert_array_equal(act(10.0), evaluation.gaussian_policy_fn(ac, params, stats)(
      obs, None))
  assert float(jnp.max(jnp.abs(act(None)[0] - act(10.0)[0]))) > 1e-4
  np.testing.assert_allclose(act(None)[1], act(10.0)[1], rtol=1e-6)


def test_obs_clip_is_validated():
  assert PPOConfig().obs_clip == 10.0
  PPOConfig(obs_clip=None).validate()
  for bad in (0.0, -1.0):
    with pytest.raises(ValueError, match="obs_clip must be None or > 0"):
      PPOConfig(obs_clip=bad).validate()
