"""The training diagnostics that tell standing from falling and show the controller's cap:
episode lengths and the share of steps the standard task would end on, at either horizon;
the learned reward's spread; their per-run, count-weighted columns. Values worked by hand
on the point mass (``envs.probe``), pushed out of its box by a constant action."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cgail_jax import envs, networks
from cgail_jax.envs.external import NoTermination
from cgail_jax.envs.probe import PointMass
from cgail_jax.host import rundir
from cgail_jax.normalization import RunningStats
from cgail_jax.ppo import train as ppo_train
from cgail_jax.ppo.acting import unroll


def pushing_policy():
  """(actor_critic, policy params) whose every action clips to +1: a linear policy with a
  zero kernel and a mean of 20, its std far below that."""
  ac = networks.make_actor_critic(1, policy_hidden=(), value_hidden=(4,))
  params = ac.init(jax.random.PRNGKey(0), 1)["policy"]
  params = jax.tree_util.tree_map_with_path(
      lambda path, x: (jnp.full_like(x, 20.0) if "bias" in str(path[-1])
                       else jnp.zeros_like(x) if "kernel" in str(path[-1]) else x), params)
  return ac, params


def rollout_metrics(env, length: int, episode_length: int):
  """``episode_metrics`` of one unroll of one env pushed right from the origin."""
  env = envs.wrap_for_training(env, episode_length)
  ac, params = pushing_policy()
  state = env.reset(jax.random.split(jax.random.PRNGKey(1), 1))
  _, traj, stats = unroll(env, ac, params, RunningStats.create(1), state,
                          jax.random.PRNGKey(2), length)
  np.testing.assert_array_equal(traj.action, 1.0)
  return jax.device_get(ppo_train.episode_metrics(stats, traj))


def box():
  # from 0, steps of 0.1: x = 0.3 on the 3rd step is the first outside |x| <= 0.25
  return PointMass(dim=1, max_step=0.1, bound=0.25, init_range=0.0)


def test_standard_horizon_counts_each_fall_as_the_one_unhealthy_step():
  m = rollout_metrics(box(), length=9, episode_length=100)
  # three episodes of 3 steps, each ended by the fall on its 3rd: 3 of the 9 steps
  assert float(m["env/episodes"]) == 3.0
  np.testing.assert_allclose(m["env/episode_length"], 3.0)
  np.testing.assert_allclose(m["env/unhealthy_fraction"], 3 / 9)


def test_fixed_horizon_counts_every_step_spent_fallen():
  m = rollout_metrics(NoTermination(box()), length=10, episode_length=5)
  # two episodes run to the limit of 5; steps 3, 4 and 5 of each lie outside the box
  assert float(m["env/episodes"]) == 2.0
  np.testing.assert_allclose(m["env/episode_length"], 5.0)
  np.testing.assert_allclose(m["env/unhealthy_fraction"], 6 / 10)


def test_a_task_that_never_ends_an_episode_has_no_unhealthy_steps():
  m = rollout_metrics(PointMass(dim=1, init_range=0.0), length=6, episode_length=4)
  np.testing.assert_allclose(m["env/unhealthy_fraction"], 0.0)
  np.testing.assert_allclose(m["env/episode_length"], 4.0)  # the one that ended, at 4


def test_per_run_columns_weight_episode_lengths_by_their_counts():
  # two runs x three iterations; run 0 ends episodes of 10 (twice) and 40 (once) steps
  metrics = {"env/episode_length": np.array([[10.0, 0.0, 40.0], [0.0, 0.0, 0.0]]),
             "env/episodes": np.array([[2.0, 0.0, 1.0], [0.0, 0.0, 0.0]]),
             "disc/reward_std": np.array([[1.0, 2.0, 3.0], [0.5, 0.5, 0.5]])}
  row = rundir.host_scalars_per_run(metrics, ["a", "b"],
                                    ["env/episode_length", "disc/reward_std"])
  np.testing.assert_allclose(row["env/episode_length[a]"], (2 * 10 + 40) / 3)
  assert np.isnan(row["env/episode_length[b]"])  # no episode ended: blank, not 0
  np.testing.assert_allclose(row["env/episode_length"], (2 * 10 + 40) / 3)
  np.testing.assert_allclose([row["disc/reward_std[a]"], row["disc/reward_std[b]"]],
                             [2.0, 0.5])


@pytest.fixture(scope="module")
def gail_step():
  """One GAIL iteration's metrics on the point mass, with its rollout's learned rewards."""
  from cgail_jax.adversarial import Adversarial, AdversarialConfig, AdversarialHParams
  from cgail_jax.data import demos
  from cgail_jax.ppo import PPO, PPOConfig
  env = envs.wrap_for_training(PointMass(), 20)
  ppo = PPO.create(PPOConfig(num_envs=4, unroll_length=5, num_unrolls=1, num_minibatches=1,
                             num_epochs=1, policy_hidden=(8,), value_hidden=(8,)), env, 2)
  obs = np.random.default_rng(3).uniform(-1, 1, (65, 2)).astype(np.float32)
  traj = demos.Trajectories.from_episodes([obs], [np.clip(-obs[:-1] / 0.1, -1, 1)],
                                          [np.zeros(64, np.float32)], [False])
  expert = demos.ExpertData.from_trajectories(traj)
  adv = Adversarial.create(ppo, AdversarialConfig(disc_hidden=(8,), disc_updates=1,
                                                  disc_batch_size=16), expert)
  hparams = AdversarialHParams(k=10.0).as_arrays()
  state = adv.init(jax.random.PRNGKey(4), 2, 2)
  key = jax.random.PRNGKey(5)
  _, metrics = jax.jit(adv.train_step)(hparams, state, key, expert)
  # the rewards train_step gives PPO: the same rollout, after the same discriminator step
  k_collect, k_disc, _ = jax.random.split(key, 3)
  ppo_state, traj, _ = adv.ppo.collect(state.ppo, k_collect)
  state = state.replace(ppo=ppo_state)
  flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[3:]), traj)
  state, _ = adv.disc_step(hparams, state, flat, expert, k_disc)
  return jax.device_get(metrics), np.asarray(adv.rewards(hparams, state, traj))


def test_reward_std_is_the_spread_of_the_rollouts_learned_rewards(gail_step):
  metrics, rewards = gail_step
  assert rewards.size == 20  # every env step of the rollout
  np.testing.assert_allclose(metrics["disc/reward_std"], rewards.std(), rtol=1e-5)
  np.testing.assert_allclose(metrics["disc/reward_mean"], rewards.mean(), rtol=1e-5)
  for name in ("disc/expert_D_std", "disc/policy_D_std", "disc/expert_at_cap",
               "disc/policy_at_cap", "env/episode_length", "env/unhealthy_fraction"):
    assert np.isfinite(metrics[name]), name
