"""GAIL and controlled GAIL in one program on the point-mass probe: learning, vmap over k
and seeds equal to solo runs, and an interrupted-then-resumed run equal to a straight one."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cgail_jax import envs, evaluation
from cgail_jax.data import demos
from cgail_jax.host import loop, rundir
from cgail_jax.adversarial import Adversarial, AdversarialConfig, AdversarialHParams
from cgail_jax.envs.probe import PointMass
from cgail_jax.ppo import PPO, PPOConfig, PPOHParams
from cgail_jax.step import make_chunk

EPISODE = 50
PPO_CONFIG = PPOConfig(num_envs=64, unroll_length=10, num_unrolls=2, num_minibatches=4,
                       num_epochs=4, policy_hidden=(32, 32), value_hidden=(64, 64))


def expert_demos(raw, n=16):
  out = jax.device_get(jax.jit(lambda k: evaluation.rollout_episodes(
      raw, lambda o, _: raw.expert_action(o), k, n, EPISODE))(jax.random.PRNGKey(0)))
  lengths = out["length"]
  trajectories = demos.Trajectories.from_episodes(
      [out["obs"][i, :lengths[i] + 1] for i in range(n)],
      [out["action"][i, :lengths[i]] for i in range(n)],
      [out["reward"][i, :lengths[i]] for i in range(n)],
      [bool(t) for t in out["terminated"]])
  return demos.ExpertData.from_trajectories(trajectories)


@pytest.fixture(scope="module")
def setup():
  raw = PointMass()
  expert = expert_demos(raw)
  ppo = PPO.create(PPO_CONFIG, envs.wrap_for_training(raw, EPISODE), raw.action_size)
  adv = Adversarial.create(ppo, AdversarialConfig("gail", (64, 64), 4, 128), expert)
  init = jax.jit(jax.vmap(lambda k: adv.init(k, 2, 2)))
  chunk = make_chunk(adv.train_step, 10)

  @jax.jit
  def returns(state, key):
    def one(s):
      policy = evaluation.gaussian_policy_fn(ppo.actor_critic, s.ppo.params["policy"],
                                             s.ppo.obs_stats)
      return evaluation.evaluate(raw, policy, key, 256, EPISODE)[0].mean()
    return jax.vmap(one)(state)

  def anchor(policy_fn):
    return float(jax.jit(lambda k: evaluation.evaluate(raw, policy_fn, k, 256, EPISODE)[0]
                         .mean())(jax.random.PRNGKey(7)))

  random = anchor(evaluation.random_policy_fn(2))
  best = anchor(lambda o, _: raw.expert_action(o))
  return adv, expert, init, chunk, returns, random, best


def hparams(ks):
  return jax.vmap(lambda k: AdversarialHParams(
      PPOHParams(learning_rate=1e-3, entropy_cost=1e-3, discount=0.95), k, 1e-3).as_arrays()
  )(jnp.asarray(ks, jnp.float32))


def test_gail_and_controlled_gail_learn_and_vmap_equals_solo(setup):
  adv, expert, init, chunk, returns, random, best = setup
  ks = [0.0, 1.0, 10.0]
  keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(3))
  state = init(keys)
  run_keys = jax.vmap(lambda i: jax.random.PRNGKey(50 + i))(jnp.arange(3))
  for c in range(3):  # 30 iterations, 38,400 env steps per run
    run_keys = jax.vmap(lambda k: jax.random.split(k)[0])(run_keys)
    state, metrics = chunk(hparams(ks), state, run_keys, expert)
    if c == 0:  # the first chunk from init: the vmapped grid compared with a solo run below
      batched, first_keys = state, run_keys
  score = (np.asarray(returns(state, jax.random.PRNGKey(7))) - random) / (best - random)
  assert random < 30.0 < best
  assert np.all(score[:2] > 0.8), score  # GAIL and C-GAIL k = 1 near the expert
  assert score[2] > 0.0, score           # k = 10 restrains D hard: slower, but learning
  # the controller acts: with k = 10, |D - 1/2| ends smaller than with k = 0
  gap = np.asarray(metrics["disc/abs_D_minus_half"])[:, -1]
  assert gap[2] < gap[0], gap
  # slice i of the vmapped (k, seed) grid equals the solo run with k_i and seed i
  i = 1
  solo, _ = chunk(hparams(ks[i:i + 1]), init(keys[i:i + 1]), first_keys[i:i + 1], expert)
  jax.tree.map(lambda b, s: np.testing.assert_allclose(b[i], s[0], rtol=1e-3, atol=1e-4),
               (batched.ppo.params, batched.disc_params), (solo.ppo.params, solo.disc_params))


def test_resumed_run_ends_with_the_same_parameters(setup, tmp_path):
  adv, expert, init, chunk, _, _, _ = setup
  hp = hparams([1.0])

  def chunk_fn(state, keys):
    split = jax.vmap(jax.random.split)(keys)
    state, metrics = chunk(hp, state, split[:, 1], expert)
    return state, split[:, 0], metrics

  def fresh():
    return init(jax.vmap(jax.random.PRNGKey)(jnp.arange(1))), jax.vmap(jax.random.PRNGKey)(
        jnp.arange(1) + 9)

  straight = rundir.RunDir.create(tmp_path / "straight", {"args": {}})
  s0, k0 = fresh()
  final, _, _ = loop.train_loop(straight, chunk_fn, s0, k0, start_chunk=0, num_chunks=2,
                                env_steps_per_chunk=1)

  broken = rundir.RunDir.create(tmp_path / "broken", {"args": {}})
  s0, k0 = fresh()
  loop.train_loop(broken, chunk_fn, s0, k0, start_chunk=0, num_chunks=1, env_steps_per_chunk=1)
  reopened = rundir.RunDir.open(tmp_path / "broken")
  template_state, template_key = fresh()
  start, tree = reopened.restore_checkpoint({"state": template_state, "key": template_key})
  assert start == 1
  resumed, _, _ = loop.train_loop(reopened, chunk_fn, tree["state"], tree["key"],
                                  start_chunk=start, num_chunks=2, env_steps_per_chunk=1)
  jax.tree.map(lambda a, b: np.testing.assert_array_equal(np.asarray(a), np.asarray(b)),
               (final.ppo.params, final.disc_params), (resumed.ppo.params, resumed.disc_params))


def test_nan_stops_the_run_naming_step_and_quantity_and_keeps_last_checkpoint(tmp_path):
  run = rundir.RunDir.create(tmp_path / "run", {"args": {}})

  def chunk_fn(state, key):
    bad = jnp.where(state >= 1.0, jnp.nan, 0.5)  # the second chunk diverges
    return state + 1.0, key, {"disc/bce": bad, "ppo/entropy": jnp.ones(3)}

  with pytest.raises(rundir.TrainingDiverged, match=r"chunk 2 \(env step 20\): disc/bce"):
    loop.train_loop(run, chunk_fn, jnp.zeros(()), jax.random.PRNGKey(0), start_chunk=0,
                    num_chunks=3, env_steps_per_chunk=10)
  chunk, tree = run.restore_checkpoint({"state": jnp.zeros(()), "key": jax.random.PRNGKey(0)})
  assert chunk == 1 and float(tree["state"]) == 1.0


@pytest.mark.parametrize("normalize", [False, True])
def test_reward_normalization_tracks_the_learned_reward_only_when_on(setup, normalize):
  adv, expert = setup[:2]
  adv = Adversarial(adv.ppo, adv.disc, AdversarialConfig("gail", (64, 64), 4, 128,
                                                         normalize_reward=normalize),
                    adv.expert_obs_stats)
  hp = jax.tree.map(lambda x: x[0], hparams([0.0]))
  state = adv.init(jax.random.PRNGKey(0), 2, 2)
  step = jax.jit(lambda s, k: adv.train_step(hp, s, k, expert))
  new, metrics = step(state, jax.random.PRNGKey(1))
  stats = new.reward_stats
  n = PPO_CONFIG.num_envs * PPO_CONFIG.unroll_length * PPO_CONFIG.num_unrolls
  if normalize:  # one rollout merged into near-empty stats: its mean, its count
    np.testing.assert_allclose(float(stats.mean[0]), float(metrics["disc/reward_mean"]),
                               rtol=1e-3)
    np.testing.assert_allclose(float(stats.count), n, rtol=1e-6)
    assert float(stats.var[0]) > 0.0
  else:
    np.testing.assert_array_equal(np.asarray(stats.count), np.asarray(state.reward_stats.count))
