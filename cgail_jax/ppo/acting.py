"""Acting: one policy step and an unroll of the batched environment."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from cgail_jax import envs, networks
from cgail_jax.envs import nonfinite
from cgail_jax.normalization import OBS_CLIP, RunningStats
from cgail_jax.ppo.types import Transition


def policy_step(actor_critic, policy_params, obs_stats: RunningStats, obs, key,
                deterministic: bool = False, obs_clip: float | None = OBS_CLIP):
  """Actions for raw observations float32 [B, obs_size].

  Returns (raw_action, log_prob): float32 [B, act_size] and [B], the Gaussian sample
  (before ``networks.env_action``) and its Gaussian log-density. With ``deterministic``
  the raw action is the mean. ``obs_clip``: ``RunningStats.normalize``'s clip.
  """
  mean, log_std = actor_critic.policy.apply(policy_params,
                                            obs_stats.normalize(obs, obs_clip))
  raw = mean if deterministic else networks.sample_action(key, mean, log_std)
  return raw, networks.gaussian_log_prob(mean, log_std, raw)


class EpisodeStats(NamedTuple):
  """Returns and lengths of the episodes that ended during an unroll, how many of its steps
  were in states the standard task ends an episode in, and the non-finite steps that ended
  others (not counted as finished)."""

  return_sum: jnp.ndarray   # float32 [], sum of the finished episodes' returns
  count: jnp.ndarray        # float32 [], how many finished
  length_sum: jnp.ndarray   # float32 [], sum of the finished episodes' lengths (env steps)
  unhealthy: jnp.ndarray    # float32 [], steps the standard task would have ended on
  nonfinite: jnp.ndarray    # float32 [], steps that were not finite (envs.nonfinite)


def unroll(env, actor_critic, policy_params, obs_stats, env_state, key, length: int,
           obs_clip: float | None = OBS_CLIP):
  """Steps the batched ``env`` ``length`` times with the stochastic policy (``obs_clip``
  as ``policy_step``'s).

  Returns (env_state, Transition with leaves [length, B, ...], EpisodeStats).
  """

  def step(carry, step_key):
    state = carry
    raw, log_prob = policy_step(actor_critic, policy_params, obs_stats, state.obs, step_key,
                                obs_clip=obs_clip)
    action = networks.env_action(raw, actor_critic.policy.action_squash)
    next_state = env.step(state, action)
    truncation = next_state.info["truncation"]
    done = next_state.done
    bad = nonfinite.flag(next_state.info)
    ended = done if bad is None else done * (1.0 - bad)  # a non-finite end is no episode's
    transition = Transition(
        obs=state.obs, raw_action=raw, action=action, log_prob=log_prob,
        reward=next_state.reward, next_obs=next_state.info["final_obs"],
        termination=ended * (1.0 - truncation), truncation=truncation, nonfinite=bad)
    episode = next_state.info["episode_metrics"]
    # at the fixed horizon the wrapper flags a fall (envs.HealthFlag); else a fall ends it
    unhealthy = next_state.info.get(envs.UNHEALTHY, transition.termination)
    if bad is not None:  # a non-finite step's flag may be NaN; it is no fall
      unhealthy = jnp.where(bad > 0.5, 0.0, unhealthy)
    stats = EpisodeStats(jnp.sum(ended * episode["sum_reward"]), jnp.sum(ended),
                         jnp.sum(ended * episode["length"]), jnp.sum(unhealthy),
                         jnp.zeros(()) if bad is None else jnp.sum(bad))
    return next_state, (transition, stats)

  env_state, (traj, stats) = jax.lax.scan(step, env_state, jax.random.split(key, length))
  return env_state, traj, jax.tree.map(jnp.sum, stats)
