"""Episode returns of any policy, on device: one jitted scan over a batch of episodes."""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
from brax.envs.wrappers import training as brax_training

from cgail_jax import networks
from cgail_jax.envs import EPISODE_LENGTH, nonfinite
from cgail_jax.normalization import OBS_CLIP
from cgail_jax.ppo import acting

# policy_fn(obs float32 [B, obs_size], key) -> env action float32 [B, act_size] in [-1, 1]
PolicyFn = Callable[[jnp.ndarray, jnp.ndarray], jnp.ndarray]


def gaussian_policy_fn(actor_critic, policy_params, obs_stats,
                       deterministic: bool = True, obs_clip: float | None = OBS_CLIP) -> PolicyFn:
  """The env action of a trained Gaussian policy (of its mean when ``deterministic``),
  squashed as ``actor_critic.policy.action_squash`` says: clip(mean) or tanh(mean).
  ``obs_clip``: the normalised observations' clip, the ``PPOConfig.obs_clip`` it trained
  with."""

  def policy_fn(obs, key):
    raw, _ = acting.policy_step(actor_critic, policy_params, obs_stats, obs, key,
                                deterministic, obs_clip)
    return networks.env_action(raw, actor_critic.policy.action_squash)

  return policy_fn


def random_policy_fn(action_size: int) -> PolicyFn:
  """Uniform actions in [-1, 1]: the 0 of the normalised score."""

  def policy_fn(obs, key):
    return jax.random.uniform(key, (obs.shape[0], action_size), minval=-1.0, maxval=1.0)

  return policy_fn


def batched_episode_env(env, episode_length: int = EPISODE_LENGTH):
  """``env`` batched with a time limit and no automatic reset."""
  return brax_training.EpisodeWrapper(brax_training.VmapWrapper(env), episode_length, 1)


def rollout_episodes(env, policy_fn: PolicyFn, key, num_episodes: int,
                     episode_length: int = EPISODE_LENGTH):
  """Runs ``num_episodes`` episodes in parallel until termination or the time limit.

  Args:
    env: an unbatched env (``envs.make``).

  Returns a dict of arrays: ``obs`` float32 [E, T+1, obs_size], ``action`` [E, T, act],
  ``reward`` [E, T], ``alive`` [E, T] (1 while the episode runs: steps after a
  termination are padding), ``return`` [E], ``length`` int32 [E], ``terminated`` bool [E],
  ``nonfinite`` bool [E] (the episode met a step that was not finite, ``envs.nonfinite``:
  it ended there, scored as a termination, its last observation the one before).
  Pure and jittable with ``num_episodes`` and ``episode_length`` static.
  """
  benv = batched_episode_env(env, episode_length)
  k_reset, k_act = jax.random.split(key)
  state = benv.reset(jax.random.split(k_reset, num_episodes))

  def step(carry, step_key):
    state, alive = carry
    action = policy_fn(state.obs, step_key)
    nstate = benv.step(state, action)
    bad = nonfinite.flag(nstate.info)
    out = {"obs": state.obs, "action": action, "reward": nstate.reward * alive,
           "alive": alive, "next_obs": nstate.obs,
           "nonfinite": jnp.zeros_like(alive) if bad is None else bad * alive}
    terminated = nstate.done * (1.0 - nstate.info["truncation"])
    return (nstate, alive * (1.0 - terminated)), out

  alive0 = jnp.ones((num_episodes,))
  (_, alive), out = jax.lax.scan(step, (state, alive0),
                                 jax.random.split(k_act, episode_length))
  out = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), out)  # [E, T, ...]
  obs = jnp.concatenate([out["obs"], out["next_obs"][:, -1:]], axis=1)
  length = jnp.sum(out["alive"], axis=1).astype(jnp.int32)
  return {
      "obs": obs, "action": out["action"], "reward": out["reward"], "alive": out["alive"],
      "return": jnp.sum(out["reward"], axis=1), "length": length,
      "terminated": alive < 0.5, "nonfinite": jnp.any(out["nonfinite"] > 0.5, axis=1),
  }


class Episodes(NamedTuple):
  """What ``evaluate`` returns of ``num_episodes`` episodes."""

  returns: jnp.ndarray    # float32 [E]
  lengths: jnp.ndarray    # int32 [E]
  nonfinite: jnp.ndarray  # bool [E], ended by a non-finite step (``rollout_episodes``)


def evaluate(env, policy_fn: PolicyFn, key, num_episodes: int,
             episode_length: int = EPISODE_LENGTH) -> Episodes:
  """``rollout_episodes``' returns, lengths and non-finite ends, [num_episodes] each."""
  out = rollout_episodes(env, policy_fn, key, num_episodes, episode_length)
  return Episodes(out["return"], out["length"], out["nonfinite"])
