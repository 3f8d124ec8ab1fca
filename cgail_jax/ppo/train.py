"""PPO as pure functions: one iteration is one jitted step, training a scan of steps.

``PPO`` bundles the static parts (config, environment, networks, optimiser); its methods
are pure and jittable. ``train_step(hparams, state, key)`` collects a rollout, asks
``reward_fn`` for the rewards to optimise, and runs the clipped-surrogate epochs; the
adversarial trainers call ``collect`` and ``learn`` themselves with a learned reward.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
import optax

from cgail_jax import networks
from cgail_jax.envs import nonfinite
from cgail_jax.normalization import RunningStats, exact_if_all, masked_mean
from cgail_jax.ppo import acting, losses
from cgail_jax.ppo.types import PPOConfig, PPOHParams, TrainState, Transition

RewardFn = Callable[[Transition], jnp.ndarray]


def env_reward(traj: Transition) -> jnp.ndarray:
  """The environment's own reward, float32 [...]: what an expert trains on."""
  return traj.reward


def _flatten_time_batch(x):
  return x.reshape((-1,) + x.shape[3:])


def _segments(x):
  """[U, T, B, ...] -> [U * B, T, ...]: one row per unroll segment of one env."""
  x = jnp.moveaxis(x, 2, 1)
  return x.reshape((-1,) + x.shape[2:])


@dataclasses.dataclass(frozen=True)
class PPO:
  """Static parts of a PPO learner on a batched (``wrap_for_training``) env."""

  config: PPOConfig
  env: Any
  actor_critic: networks.ActorCritic

  @classmethod
  def create(cls, config: PPOConfig, env, action_size: int) -> "PPO":
    config.validate()
    ac = networks.make_actor_critic(action_size, config.policy_hidden,
                                    config.value_hidden, config.activation,
                                    config.policy_std, config.action_squash,
                                    config.policy_out_scale, config.policy_min_std,
                                    config.policy_init_std)
    return cls(config, env, ac)

  @property
  def optimizer(self) -> optax.GradientTransformation:
    # The learning rate and clip norm are traced (hparams), applied in ``_apply_grads``.
    return optax.scale_by_adam(eps=self.config.adam_eps)

  def init(self, key, observation_size: int) -> TrainState:
    """A fresh state: network parameters, optimiser, statistics, reset environments."""
    k_net, k_env = jax.random.split(key)
    params = self.actor_critic.init(k_net, observation_size)
    env_state = self.env.reset(jax.random.split(k_env, self.config.num_envs))
    if self.config.staggered_starts:
      env_state = self.staggered(env_state, jax.random.fold_in(k_env, 1))
    return TrainState(
        params=params, opt_state=self.optimizer.init(params),
        obs_stats=RunningStats.create(observation_size), env_state=env_state,
        env_steps=jnp.zeros((), jnp.float32), iteration=jnp.zeros((), jnp.int32))

  def collect(self, state: TrainState, key):
    """Rollout of ``num_unrolls * unroll_length`` steps of every env.

    Returns (state with the new env state and step count, Transition [U, T, B, ...],
    EpisodeStats).
    """
    cfg = self.config
    length = cfg.num_unrolls * cfg.unroll_length
    env_state = state.env_state
    if cfg.fresh_resets:
      key, k_reset = jax.random.split(key)
      env_state = self.fresh_restarts(env_state, k_reset)
    env_state, traj, stats = acting.unroll(
        self.env, self.actor_critic, state.params["policy"], state.obs_stats,
        env_state, key, length, cfg.obs_clip)
    traj = jax.tree.map(
        lambda x: x.reshape((cfg.num_unrolls, cfg.unroll_length) + x.shape[1:]), traj)
    state = state.replace(env_state=env_state,
                          env_steps=state.env_steps + cfg.steps_per_iteration)
    return state, traj, stats

  def staggered(self, env_state, key):
    """``env_state`` with each env's episode counter (brax's EpisodeWrapper ``steps``) drawn
    uniformly in [0, episode_length): its first episode ends after the rest of the limit."""
    length = getattr(self.env, "episode_length", None)
    if length is None or "steps" not in env_state.info:
      raise ValueError("staggered_starts needs an env with a time limit (wrap_for_training)")
    steps = jax.random.randint(key, env_state.info["steps"].shape, 0, length)
    return env_state.replace(info=dict(env_state.info, steps=steps.astype(
        env_state.info["steps"].dtype)))

  def fresh_restarts(self, env_state, key):
    """``env_state`` whose automatic resets (brax's AutoResetWrapper keeps the restart state
    in ``info``) start from newly drawn initial states, one per env."""
    fresh = self.env.reset(jax.random.split(key, self.config.num_envs))
    info = dict(env_state.info, first_pipeline_state=fresh.pipeline_state,
                first_obs=fresh.obs)
    return env_state.replace(info=info)

  def advantages(self, params, obs_stats, traj: Transition, rewards, hparams):
    """GAE within each segment; traj leaves [U, T, ...], rewards [U, T, ...] (time on
    axis 1: [U, T, B] for a rollout, [N, T] for a minibatch of segments)."""
    value = lambda o: self.actor_critic.value.apply(
        params["value"], obs_stats.normalize(o, self.config.obs_clip))
    swap = lambda x: jnp.swapaxes(x, 0, 1)  # scan over T
    done = jnp.maximum(traj.termination, traj.truncation)
    keep = None
    if traj.nonfinite is not None:  # a non-finite step ends its episode, and adds nothing
      done, keep = jnp.maximum(done, traj.nonfinite), swap(traj.nonfinite < 0.5)
    mask = swap(1.0 - traj.truncation) if self.config.truncation == "mask" else None
    args = (swap(rewards * hparams.reward_scale), swap(value(traj.obs)),
            swap(value(traj.next_obs)), swap(traj.termination), swap(done))
    adv, targets = losses.gae(*args, hparams.discount, hparams.gae_lambda, mask, keep)
    if self.config.advantage_estimator == "lookahead":
      adv = losses.lookahead_advantages(*args, targets, hparams.discount, mask, keep)
    return swap(adv), swap(targets)

  def learn(self, hparams: PPOHParams, state: TrainState, traj: Transition, rewards, key,
            policy_term=None, term_data=None):
    """Observation statistics update, GAE, then epochs x minibatches of PPO updates.

    ``policy_term`` and ``term_data`` (leaves [U, T, B, ...], shuffled with the rollout)
    go to ``ppo_loss``; None, the default, trains PPO as it was.
    A non-finite step (``traj.nonfinite``) is left out of every mean of the loss; its
    observation, from which the step went non-finite, is a finite one the policy acted on
    and goes into the statistics as any other (the placeholders are its reward and
    ``next_obs``).
    Returns (state, metrics averaged over all updates).
    """
    cfg = self.config
    finite = nonfinite.finite_mask(traj)  # bool [U, T, B]
    obs_stats = (state.obs_stats.update(traj.obs) if cfg.normalize_observations
                 else state.obs_stats)
    fixed = {"obs": obs_stats.normalize(traj.obs, cfg.obs_clip), "raw_action": traj.raw_action,
             "old_log_prob": traj.log_prob}
    if term_data is not None:
      fixed["term_data"] = term_data
    if finite is not None:
      fixed["weight"] = finite

    def with_advantages(params):
      adv, targets = self.advantages(params, obs_stats, traj, rewards, hparams)
      return jax.tree.map(_flatten_time_batch,
                          dict(fixed, advantages=adv, targets=targets))

    if cfg.advantages_per_minibatch:
      # Rows are whole segments [U * B, T, ...]; each minibatch's GAE uses the values of
      # the parameters it is about to update.
      data = jax.tree.map(_segments, dict(fixed, traj=traj, rewards=rewards))
    else:
      data = with_advantages(state.params)
    num = data["old_log_prob"].shape[0]
    policy_on = state.iteration >= hparams.policy_delay

    def minibatch_update(carry, batch):
      params, opt_state = carry
      if cfg.advantages_per_minibatch:
        batch = dict(batch)
        adv, targets = self.advantages(params, obs_stats, batch.pop("traj"),
                                       batch.pop("rewards"), hparams)
        batch = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]),
                             dict(batch, advantages=adv, targets=targets))
      if cfg.normalize_advantages:
        a, w = batch["advantages"], batch.get("weight")
        normalized = (a - a.mean()) / (a.std() + 1e-8)
        if w is not None:
          masked = (a - a.mean(where=w)) / (a.std(where=w) + 1e-8)
          # 0 where the minibatch keeps no step (its mean is then 0 / 0)
          masked = jnp.where(w, masked, 0.0)
          normalized = exact_if_all(w, normalized, masked)
        batch = dict(batch, advantages=normalized)
      grads, metrics = jax.grad(losses.ppo_loss, has_aux=True)(
          params, self.actor_critic, hparams=hparams, policy_term=policy_term, **batch)
      grads = dict(grads, policy=jax.tree.map(lambda g: jnp.where(policy_on, g, 0.0),
                                              grads["policy"]))
      params, opt_state = self._apply_grads(params, opt_state, grads, hparams)
      return (params, opt_state), metrics

    def epoch(carry, epoch_key):
      # Without advantages_per_epoch every epoch uses ``data``'s, from the initial values.
      epoch_data = with_advantages(carry[0]) if cfg.advantages_per_epoch else data
      if cfg.action_squash == "tanh":  # clip: the key is the permutation's alone, as before
        epoch_key, k_noise = jax.random.split(epoch_key)
      perm = jax.random.permutation(epoch_key, num)
      shuffled = jax.tree.map(
          lambda x: x[perm].reshape((cfg.num_minibatches, -1) + x.shape[1:]), epoch_data)
      if cfg.action_squash == "tanh":
        # the entropy's reparameterised sample: fresh noise for every minibatch row
        raw = shuffled["raw_action"]
        shuffled["entropy_noise"] = jax.random.normal(k_noise, raw.shape, raw.dtype)
      return jax.lax.scan(minibatch_update, carry, shuffled)

    (params, opt_state), metrics = jax.lax.scan(
        epoch, (state.params, state.opt_state), jax.random.split(key, cfg.num_epochs))
    metrics = jax.tree.map(jnp.mean, metrics)
    state = state.replace(params=params, opt_state=opt_state, obs_stats=obs_stats,
                          iteration=state.iteration + 1)
    return state, metrics

  def _apply_grads(self, params, opt_state, grads, hparams):
    norm = optax.global_norm(grads)
    grads = jax.tree.map(lambda g: g * jnp.minimum(1.0, hparams.max_grad_norm / (norm + 1e-6)),
                         grads)
    updates, opt_state = self.optimizer.update(grads, opt_state, params)
    params = jax.tree.map(lambda p, u: p - hparams.learning_rate * u, params, updates)
    return params, opt_state

  def train_step(self, hparams: PPOHParams, state: TrainState, key,
                 reward_fn: RewardFn = env_reward):
    """One PPO iteration on ``reward_fn``'s rewards. Returns (state, metrics)."""
    k_collect, k_learn = jax.random.split(key)
    state, traj, stats = self.collect(state, k_collect)
    state, metrics = self.learn(hparams, state, traj, reward_fn(traj), k_learn)
    metrics = dict(metrics, **episode_metrics(stats, traj))
    return state, metrics


def episode_metrics(stats: acting.EpisodeStats, traj: Transition) -> dict:
  """Training-episode diagnostics from an unroll. ``env/episode_return`` and
  ``env/episode_length`` (env steps) are NaN-free (0 when no episode ended; the host loop
  weights them by ``env/episodes``, see ``rundir.COUNT_WEIGHTED``);
  ``env/unhealthy_fraction``: the share of the rollout's steps in states where the
  standard task ends an episode (at the fixed horizon the agent lies fallen; at the
  standard one, the falls themselves); the non-finite steps' count (summed over a chunk,
  ``rundir.SUMMED``) and nothing else of theirs."""
  count = jnp.maximum(stats.count, 1.0)
  finite = nonfinite.finite_mask(traj)
  return {
      "env/episode_return": stats.return_sum / count,
      "env/episode_length": stats.length_sum / count,
      "env/episodes": stats.count,
      nonfinite.METRIC: stats.nonfinite,
      "env/reward_per_step": masked_mean(traj.reward, finite),
      "env/unhealthy_fraction": stats.unhealthy / traj.reward.size,
  }
