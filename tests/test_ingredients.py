"""The imitation recipes' ingredients each do what they say, against independent references:
the discriminator's running input statistics against numpy, the replay's contents against a
Python ring, the gradient penalty against a hand computation on a linear discriminator,
fresh restart states at automatic resets, staggered first episodes, the "logit" reward, the
policy delay; and GAIL with every ingredient on still learns the point-mass probe. CPU,
pointmass only."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cgail_jax import envs, evaluation
from cgail_jax.adversarial import Adversarial, AdversarialConfig, AdversarialHParams
from cgail_jax.data import demos
from cgail_jax.discriminator import Batch, Discriminator, gradient_penalty
from cgail_jax.envs.probe import PointMass
from cgail_jax.normalization import RunningStats
from cgail_jax.ppo import PPO, PPOConfig, PPOHParams, Transition
from cgail_jax.step import scan_steps
from cgail_jax.replay import Replay

EPISODE = 50
PPO_CONFIG = PPOConfig(num_envs=32, unroll_length=10, num_unrolls=2, num_minibatches=4,
                       num_epochs=4, policy_hidden=(32, 32), value_hidden=(64, 64))
HP = AdversarialHParams(PPOHParams(learning_rate=1e-3, entropy_cost=1e-3, discount=0.95),
                        k=0.0, disc_learning_rate=1e-3)


def constant_expert(value, n=64):
  """Expert data whose every transition is (value, value) in obs and action."""
  row = np.full((n, 2), value, np.float32)
  traj = demos.Trajectories.from_episodes([np.concatenate([row, row[:1]])], [row],
                                          [np.zeros(n, np.float32)], [False])
  return demos.ExpertData.from_trajectories(traj)


def constant_rollout(value, n=40):
  x = jnp.full((n, 2), value, jnp.float32)
  z = jnp.zeros((n,), jnp.float32)
  return Transition(obs=x, raw_action=x, action=x, log_prob=z, reward=z, next_obs=x,
                    termination=z, truncation=z)


def adversarial(expert, **config):
  raw = PointMass()
  ppo = PPO.create(PPO_CONFIG, envs.wrap_for_training(raw, EPISODE), raw.action_size)
  return Adversarial.create(ppo, AdversarialConfig("gail", (16,), 3, 8, **config), expert)


def test_running_input_statistics_match_numpy_over_both_batches():
  expert = constant_expert(0.8)
  adv = adversarial(expert, disc_input_norm="running")
  state = adv.init(jax.random.PRNGKey(0), 2, 2)
  new, _ = jax.jit(lambda s: adv.disc_step(HP.as_arrays(), s, constant_rollout(-0.4), expert,
                                           jax.random.PRNGKey(1)))(state)
  # 3 updates x (8 expert + 8 policy) samples, merged into the initial near-empty stats
  seen = np.concatenate([np.full((24, 2), 0.8), np.full((24, 2), -0.4)])
  for stats in (new.obs_stats, new.act_stats):
    np.testing.assert_allclose(np.asarray(stats.mean), seen.mean(0), rtol=1e-4)
    np.testing.assert_allclose(np.asarray(stats.var), seen.var(0), rtol=1e-4)
    np.testing.assert_allclose(float(stats.count), 48 + 1e-4, rtol=1e-6)
  # the default keeps the demos' fixed statistics: the state's are untouched
  fixed = adversarial(expert)
  state = fixed.init(jax.random.PRNGKey(0), 2, 2)
  same, _ = fixed.disc_step(HP.as_arrays(), state, constant_rollout(-0.4), expert,
                            jax.random.PRNGKey(1))
  np.testing.assert_array_equal(np.asarray(same.obs_stats.count), np.float32(1e-4))
  assert fixed.input_stats(same)[1] is None


def test_replay_is_a_ring_of_the_latest_samples():
  buf = Replay.create(5, 1, 1)
  ring = []
  for start, n in ((0, 3), (3, 3), (6, 2)):  # n <= capacity: every sample goes in, in order
    x = jnp.arange(start, start + n, dtype=jnp.float32)[:, None]
    buf = buf.insert(x, x, x, jnp.zeros(n), jax.random.PRNGKey(start))
    ring = (ring + list(range(start, start + n)))[-5:]
    assert int(buf.size) == len(ring)
  # rows written modulo 5: 0..4 got 0,1,2,3,4 then 5 over 0, 6 over 1, 7 over 2
  np.testing.assert_array_equal(np.asarray(buf.obs[:, 0]), [5, 6, 7, 3, 4])
  assert sorted(np.asarray(buf.obs[:, 0]).tolist()) == sorted(ring)
  assert int(buf.cursor) == 8 % 5
  # more new samples than capacity: a subset of the new ones fills the whole buffer
  x = jnp.arange(100, 120, dtype=jnp.float32)[:, None]
  full = buf.insert(x, x, x, jnp.zeros(20), jax.random.PRNGKey(9))
  values = np.asarray(full.obs[:, 0])
  assert int(full.size) == 5 and len(set(values)) == 5 and np.all(values >= 100)
  idx = np.asarray(Replay.create(5, 1, 1).insert(x[:2], x[:2], x[:2], jnp.zeros(2),
                                                 jax.random.PRNGKey(0))
                   .sample_indices(jax.random.PRNGKey(1), 1000))
  assert set(idx.tolist()) == {0, 1}  # only filled rows are drawn


def test_discriminator_draws_policy_batches_from_the_replay():
  expert = constant_expert(0.8)
  adv = adversarial(expert, replay_size=16)
  state = adv.init(jax.random.PRNGKey(0), 2, 2)
  step = jax.jit(lambda s, r, k: adv.disc_step(HP.as_arrays(), s, r, expert, k))
  state, _ = step(state, constant_rollout(-0.4, 12), jax.random.PRNGKey(1))
  state, _ = step(state, constant_rollout(0.3, 12), jax.random.PRNGKey(2))
  values = np.asarray(state.replay.obs[:, 0])
  # 12 of the first rollout, then 12 of the second over the oldest rows: 4 old ones left
  assert int(state.replay.size) == 16
  assert np.sum(np.isclose(values, -0.4)) == 4 and np.sum(np.isclose(values, 0.3)) == 12


def test_gradient_penalty_on_a_linear_discriminator_is_its_weights_norm():
  disc = Discriminator("gail", hidden=())
  params = disc.init(jax.random.PRNGKey(0), 3, 2)
  kernel = np.asarray(params["params"]["MLP_0"]["Dense_0"]["kernel"])[:, 0]
  stats = RunningStats(jnp.asarray([0.5, -1.0, 2.0]), jnp.asarray([4.0, 1.0, 0.25]),
                       jnp.asarray(10.0))
  rng = np.random.default_rng(0)
  batch = lambda: Batch(*(jnp.asarray(rng.normal(size=s), jnp.float32)
                          for s in ((6, 3), (6, 2), (6, 3), (6,), (6,))))
  norms = disc.input_grad_norms(params, stats, batch(), batch(), 0.99, jax.random.PRNGKey(1))
  # logit = w . [normalised obs, action] + b: the same gradient w at every point
  np.testing.assert_allclose(np.asarray(norms), np.full(6, np.linalg.norm(kernel)), rtol=1e-5)
  for target in (0.0, 1.0):
    np.testing.assert_allclose(float(gradient_penalty(norms, target)),
                               (np.linalg.norm(kernel) - target) ** 2, rtol=1e-5)


def test_gradient_penalty_enters_the_loss_with_its_traced_weight():
  expert = constant_expert(0.8)
  adv = adversarial(expert, gradient_penalty=True)
  state = adv.init(jax.random.PRNGKey(0), 2, 2)
  step = jax.jit(lambda h, s: adv.disc_step(h, s, constant_rollout(-0.4), expert,
                                            jax.random.PRNGKey(1)))
  off, m_off = step(HP.as_arrays(), state)
  on, m_on = step(HP.replace(grad_penalty=10.0).as_arrays(), state)
  assert float(m_on["disc/grad_penalty"]) > 0.0
  plain = adversarial(expert)  # the switch off: the same program as before
  base, _ = jax.jit(lambda s: plain.disc_step(HP.as_arrays(), s, constant_rollout(-0.4),
                                              expert, jax.random.PRNGKey(1)))(state)
  jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-6),
               off.disc_params, base.disc_params)
  delta = jax.tree.map(lambda a, b: float(jnp.max(jnp.abs(a - b))), on.disc_params,
                       off.disc_params)
  assert max(jax.tree.leaves(delta)) > 0.0


def limit_length_rollouts(num_envs: int, length: int, **switches):
  """A PPO learner on the probe whose rollouts are as long as its time limit, and its state."""
  raw = PointMass()
  config = dataclasses.replace(PPO_CONFIG, num_envs=num_envs, unroll_length=length,
                               num_unrolls=1, num_minibatches=1, **switches)
  ppo = PPO.create(config, envs.wrap_for_training(raw, episode_length=length), raw.action_size)
  return ppo, ppo.init(jax.random.PRNGKey(0), 2)


@pytest.mark.parametrize("fresh", [False, True])
def test_automatic_resets_start_from_fresh_states_only_when_asked(fresh):
  ppo, state = limit_length_rollouts(4, 3, fresh_resets=fresh)
  collect = jax.jit(ppo.collect)
  restarts = []
  for i in range(3):  # each 3-step rollout ends on the time limit: every env resets
    state, traj, _ = collect(state, jax.random.PRNGKey(i + 1))
    assert np.all(np.asarray(traj.truncation[0, -1]) == 1.0)
    restarts.append(np.asarray(state.env_state.obs))
  if fresh:  # two resets of one env give different states
    assert not np.allclose(restarts[0], restarts[1]) and not np.allclose(restarts[1],
                                                                         restarts[2])
  else:  # brax's convention: each env back at its own first state
    np.testing.assert_array_equal(restarts[0], restarts[1])


@pytest.mark.parametrize("staggered", [False, True])
def test_staggered_starts_spread_the_time_limit_restarts_over_the_iterations(staggered):
  ppo, state = limit_length_rollouts(64, 10, staggered_starts=staggered)
  steps = np.asarray(state.env_state.info["steps"])
  assert steps.min() >= 0 and steps.max() < 10
  _, traj, _ = jax.jit(ppo.collect)(state, jax.random.PRNGKey(1))
  truncated = np.asarray(traj.truncation[0])  # [T, B]: a 10-step rollout, a 10-step limit
  assert truncated.sum(0).max() <= 1  # no env meets the limit twice in one limit's steps
  when = {int(t) for t in np.argwhere(truncated)[:, 0]}
  if staggered:  # the first episodes end after the rest of their limit: spread out
    assert len(set(steps.tolist())) > 5 and len(when) > 5
  else:  # every env at step 0: all that did not terminate meet the limit on the last step
    assert not steps.any() and when == {9}


def test_policy_delay_trains_the_value_network_alone_for_its_iterations():
  raw = PointMass()
  config = dataclasses.replace(PPO_CONFIG, num_envs=8, unroll_length=5, num_unrolls=1,
                               num_minibatches=2, num_epochs=2)
  ppo = PPO.create(config, envs.wrap_for_training(raw, EPISODE), raw.action_size)
  step = jax.jit(ppo.train_step)
  runs = {}
  for delay in (0.0, 2.0):
    hp = dataclasses.replace(HP.ppo, policy_delay=delay).as_arrays()
    states = [ppo.init(jax.random.PRNGKey(0), 2)]
    for i in range(3):
      states.append(step(hp, states[-1], jax.random.PRNGKey(i + 1))[0])
    runs[delay] = states
  moved = lambda a, b, net: max(float(jnp.max(jnp.abs(x - y))) for x, y in zip(
      jax.tree.leaves(a.params[net]), jax.tree.leaves(b.params[net])))
  delayed = runs[2.0]
  for i in (0, 1):  # iterations 0 and 1: the policy as initialised, the value learning
    assert moved(delayed[i], delayed[i + 1], "policy") == 0.0
    assert moved(delayed[i], delayed[i + 1], "value") > 0.0
  assert moved(delayed[2], delayed[3], "policy") > 0.0  # iteration 2 updates it
  # the same value updates while the policy waits: the first iteration's data is the same
  assert moved(runs[0.0][1], delayed[1], "value") == 0.0
  for i in range(3):
    assert moved(runs[0.0][i], runs[0.0][i + 1], "policy") > 0.0


def test_logit_reward_is_log_d_minus_log_one_minus_d():
  disc = Discriminator("gail", hidden=(8,))
  params = disc.init(jax.random.PRNGKey(0), 2, 2)
  stats = RunningStats.create(2)
  x = jnp.asarray(np.random.default_rng(1).normal(size=(5, 2)), jnp.float32)
  batch = Batch(x, x, x, jnp.zeros(5), jnp.zeros(5))
  d = jax.nn.sigmoid(disc.logits(params, stats, batch, 0.99))
  np.testing.assert_allclose(np.asarray(disc.reward(params, stats, batch, 0.99, kind="logit")),
                             np.log(d) - np.log1p(-d), rtol=1e-4, atol=1e-5)
  np.testing.assert_allclose(np.asarray(disc.reward(params, stats, batch, 0.99)),
                             -np.log1p(-d), rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("algo", ["gail", "airl"])
def test_state_only_discriminator_ignores_the_action(algo):
  rng = np.random.default_rng(2)
  obs, next_obs = (jnp.asarray(rng.normal(size=(6, 3)), jnp.float32) for _ in range(2))
  acts = [jnp.asarray(rng.uniform(-1, 1, size=(6, 2)), jnp.float32) for _ in range(2)]
  batches = [Batch(obs, a, next_obs, jnp.zeros(6), jnp.zeros(6)) for a in acts]
  stats = RunningStats.create(3)
  for kind, same in (("state", True), ("state_action", False)):
    disc = Discriminator(algo, hidden=(8,), input_kind=kind)
    params = disc.init(jax.random.PRNGKey(0), 3, 2)
    first, second = (np.asarray(disc.logits(params, stats, b, 0.99)) for b in batches)
    assert np.allclose(first, second) == same, kind


def test_state_only_gradient_penalty_is_the_state_weights_norm():
  disc = Discriminator("gail", hidden=(), input_kind="state")
  params = disc.init(jax.random.PRNGKey(0), 3, 2)
  kernel = np.asarray(params["params"]["MLP_0"]["Dense_0"]["kernel"])[:, 0]
  assert kernel.shape == (3,)  # no weights on the action at all
  rng = np.random.default_rng(0)
  batch = lambda: Batch(*(jnp.asarray(rng.normal(size=s), jnp.float32)
                          for s in ((6, 3), (6, 2), (6, 3), (6,), (6,))))
  norms = disc.input_grad_norms(params, RunningStats.create(3), batch(), batch(), 0.99,
                                jax.random.PRNGKey(1))
  np.testing.assert_allclose(np.asarray(norms), np.full(6, np.linalg.norm(kernel)), rtol=1e-5)


def test_bad_ingredient_settings_are_refused():
  expert = constant_expert(0.8)
  for bad, message in ((dict(disc_input_norm="batch"), "disc_input_norm"),
                       (dict(disc_input="action"), "disc_input must be"),
                       (dict(reward="log"), "reward must be"),
                       (dict(replay_size=-1), "replay_size")):
    with pytest.raises(ValueError, match=message):
      adversarial(expert, **bad)


def test_gail_with_every_ingredient_on_learns_the_probe():
  raw = PointMass()
  out = jax.device_get(jax.jit(lambda k: evaluation.rollout_episodes(
      raw, lambda o, _: raw.expert_action(o), k, 16, EPISODE))(jax.random.PRNGKey(0)))
  lengths = out["length"]
  expert = demos.ExpertData.from_trajectories(demos.Trajectories.from_episodes(
      [out["obs"][i, :lengths[i] + 1] for i in range(16)],
      [out["action"][i, :lengths[i]] for i in range(16)],
      [out["reward"][i, :lengths[i]] for i in range(16)],
      [bool(t) for t in out["terminated"]]))
  config = dataclasses.replace(PPO_CONFIG, num_envs=64, fresh_resets=True)
  ppo = PPO.create(config, envs.wrap_for_training(raw, EPISODE), raw.action_size)
  adv = Adversarial.create(ppo, AdversarialConfig(
      "gail", (32, 32), 4, 128, disc_input_norm="running", replay_size=4096,
      gradient_penalty=True, normalize_reward=False), expert)
  hp = HP.replace(grad_penalty=1.0).as_arrays()
  chunk = jax.jit(scan_steps(lambda h, s, k: adv.train_step(h, s, k, expert), 30))
  state, _ = chunk(hp, adv.init(jax.random.PRNGKey(3), 2, 2), jax.random.PRNGKey(4))
  anchor = lambda fn: float(jax.jit(lambda k: evaluation.evaluate(raw, fn, k, 256, EPISODE)[0]
                                    .mean())(jax.random.PRNGKey(7)))
  learned = anchor(evaluation.gaussian_policy_fn(ppo.actor_critic, state.ppo.params["policy"],
                                                 state.ppo.obs_stats))
  random, best = anchor(evaluation.random_policy_fn(2)), anchor(
      lambda o, _: raw.expert_action(o))
  assert (learned - random) / (best - random) > 0.8, (learned, random, best)
