"""PPO learns the point-mass probe task, and vmap over seeds equals solo runs."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cgail_jax import envs, evaluation
from cgail_jax.envs.probe import PointMass
from cgail_jax.ppo import PPO, PPOConfig, PPOHParams
from cgail_jax.step import scan_steps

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


@functools.cache  # two tests compare against the same configuration: trace it once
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


def _brax_variant_learn_case(obs_clips):
  """Per clip of ``obs_clips``, one ``learn`` of the brax variant (one minibatch of all
  segments, 2 epochs, no entropy cost, so the minibatch order and the entropy noise drop
  out), and the same update built from brax 0.14's own pieces: ``running_statistics.update``,
  ``compute_ppo_loss`` and ``optax.adam``. The rollout has terminations, time limits and, at
  one step, an observation 40 std from the running mean. Returns (our params per clip,
  brax's in our layout): brax's update reads no clip, so it is traced and run once."""
  import optax
  from brax.training import types as brax_types
  from brax.training.acme import running_statistics, specs
  from brax.training.agents.ppo import losses as brax_losses
  from brax.training.agents.ppo import networks as brax_networks

  from cgail_jax import networks
  from cgail_jax.normalization import RunningStats
  from cgail_jax.ppo import TrainState, Transition
  U, T, B, OBS, ACT = 2, 4, 3, 3, 2
  make_ppo = lambda clip: PPO.create(PPOConfig(
      num_envs=B, unroll_length=T, num_unrolls=U, num_minibatches=1, num_epochs=2,
      policy_hidden=(8, 8), value_hidden=(16, 16), policy_std="softplus",
      action_squash="tanh", advantages_per_minibatch=True, truncation="mask",
      advantage_estimator="lookahead", adam_eps=1e-8, policy_out_scale=1.0, obs_clip=clip),
      None, ACT)
  bnet = brax_networks.make_ppo_networks(
      OBS, ACT, preprocess_observations_fn=running_statistics.normalize,
      policy_hidden_layer_sizes=(8, 8), value_hidden_layer_sizes=(16, 16))
  k_pi, k_v = jax.random.split(jax.random.PRNGKey(0))
  bparams = brax_losses.PPONetworkParams(policy=bnet.policy_network.init(k_pi),
                                         value=bnet.value_network.init(k_v))
  def ours_layout(p):  # brax's MLP names its layers hidden_i; ours, MLP_0/Dense_i
    return {"params": {"MLP_0": {f"Dense_{i}": p["params"][f"hidden_{i}"]
                                 for i in range(len(p["params"]))}}}
  to_ours = lambda bp: {"policy": ours_layout(bp.policy), "value": ours_layout(bp.value)}

  # The arrays are shaped in numpy and every jax computation is one jitted program: run
  # eagerly, brax's loss and its gradient compiled some 350 one-op programs (13 s on a CPU).
  rng = np.random.default_rng(1)
  f32 = lambda x: np.asarray(x, np.float32)
  stream = rng.normal(size=(B, U * T + 1, OBS))  # each env's observations; after a done
  stream[1, 5, 2] = 40.0                          # step, the next one is a reset's
  final = rng.normal(size=(B, U * T, OBS))        # what a done step reached
  term = np.zeros((B, U * T)); term[0, 2] = 1.0
  trunc = np.zeros((B, U * T)); trunc[2, 5] = trunc[1, 7] = 1.0
  done = np.maximum(term, trunc)
  raw_action = f32(rng.normal(size=(B, U * T, ACT)))
  old_log_prob, log_det = map(np.asarray, jax.jit(lambda a: (
      networks.gaussian_log_prob(0.1, -0.3, a), networks.tanh_log_det(a)))(raw_action))
  reward = rng.normal(size=(B, U * T))
  next_obs = np.where(done[..., None] > 0, final, stream[:, 1:])
  ours_traj = lambda x: f32(x).reshape((B, U, T) + x.shape[2:]).swapaxes(0, 1).swapaxes(1, 2)
  traj = Transition(obs=ours_traj(stream[:, :-1]), raw_action=ours_traj(raw_action),
                    action=np.tanh(ours_traj(raw_action)), log_prob=ours_traj(old_log_prob),
                    reward=ours_traj(reward), next_obs=ours_traj(next_obs),
                    termination=ours_traj(term), truncation=ours_traj(trunc))
  # brax: rows are segments [B * U, T]; next_observation is after any reset
  segs = lambda x: f32(x).reshape((B * U, T) + x.shape[2:])
  data = brax_types.Transition(
      observation=segs(stream[:, :-1]), action=np.tanh(segs(raw_action)),
      reward=segs(reward), discount=segs(1.0 - done), next_observation=segs(stream[:, 1:]),
      extras={"policy_extras": {"raw_action": segs(raw_action),
                                "log_prob": segs(old_log_prob) - segs(log_det),
                                "distribution_params": np.zeros((B * U, T, 2 * ACT), np.float32)},
              "state_extras": {"truncation": segs(trunc)}})

  prior = 1e4  # both start from statistics of 1e4 standard normal observations
  ours_stats = RunningStats(jnp.zeros(OBS), jnp.ones(OBS), jnp.asarray(prior))
  brax_stats = running_statistics.init_state(specs.Array((OBS,), jnp.dtype("float32")))
  brax_stats = brax_stats.replace(count=brax_types.UInt64(hi=0, lo=int(prior)),
                                  summed_variance=jnp.full(OBS, prior))
  hp = PPOHParams(learning_rate=3e-4, entropy_cost=0.0, discount=0.97, reward_scale=10.0)
  params = to_ours(bparams)
  states = []
  for clip in obs_clips:
    ppo = make_ppo(clip)
    state = TrainState(params=params, opt_state=ppo.optimizer.init(params),
                       obs_stats=ours_stats, env_state=None,
                       env_steps=jnp.zeros(()), iteration=jnp.zeros((), jnp.int32))
    states.append(jax.jit(ppo.learn)(hp.as_arrays(), state, traj, traj.reward,
                                     jax.random.PRNGKey(2))[0])

  @jax.jit
  def brax_update(bparams, brax_stats):
    brax_stats = running_statistics.update(brax_stats, data.observation)
    opt = optax.adam(3e-4)
    opt_state = opt.init(bparams)
    loss = lambda p: brax_losses.compute_ppo_loss(
        p, brax_stats, data, jax.random.PRNGKey(3), bnet, entropy_cost=0.0, discounting=0.97,
        reward_scaling=10.0, gae_lambda=0.95, clipping_epsilon=0.3, normalize_advantage=True,
        vf_coefficient=0.5)[0]
    for _ in range(2):
      updates, opt_state = opt.update(jax.grad(loss)(bparams), opt_state)
      bparams = optax.apply_updates(bparams, updates)
    return bparams, brax_stats

  bparams, brax_stats = brax_update(bparams, brax_stats)
  for state in states:
    np.testing.assert_allclose(state.obs_stats.mean, brax_stats.mean, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(jnp.sqrt(state.obs_stats.var), brax_stats.std, rtol=1e-5)
  return [state.params for state in states], to_ours(bparams)


def test_brax_variant_learn_with_obs_clip_none_is_brax_update():
  """Every brax option plus ``obs_clip=None``: the update is brax's to float; with the
  default clip the outlier step's normalised observation (37) is cut to 10 and the
  parameters part from brax's."""
  (ours, clipped), brax = _brax_variant_learn_case((None, 10.0))
  jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-6),
               ours, brax)
  diffs = jax.tree.leaves(jax.tree.map(lambda a, b: float(jnp.max(jnp.abs(a - b))),
                                       clipped, brax))
  assert max(diffs) > 1e-5, diffs


def test_obs_clip_is_validated():
  assert PPOConfig().obs_clip == 10.0
  PPOConfig(obs_clip=None).validate()
  for bad in (0.0, -1.0):
    with pytest.raises(ValueError, match="obs_clip must be None or > 0"):
      PPOConfig(obs_clip=bad).validate()
