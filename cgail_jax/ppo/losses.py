"""Generalised advantage estimation and the clipped-surrogate PPO loss."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from cgail_jax import networks
from cgail_jax.normalization import masked_mean

# |log pi_new - log pi_old| beyond this is clamped in the ratio (exp(20) = 4.9e8).
LOG_RATIO_LIMIT = 20.0


def gae(rewards, values, next_values, termination, done, discount, gae_lambda, mask=None,
        keep=None):
  """Advantages and value targets along the leading (time) axis.

  Args:
    rewards: float32 [T, ...], already scaled.
    values: V(s_t), float32 [T, ...].
    next_values: V(s'_t) of the true next state (before any reset), float32 [T, ...].
    termination: 1 where s'_t is terminal (no bootstrap), float32 [T, ...].
    done: 1 where the episode ended at t by termination or truncation: the trace of
      advantages does not cross it, float32 [T, ...].
    discount, gae_lambda: traced scalars.
    mask: optional float32 [T, ...], 0 where the step's TD error is dropped (brax's
      handling of time-limit steps); None keeps every step.
    keep: optional bool [T, ...], False where the step's TD error is dropped whatever it
      is (a non-finite step, which ``done`` must end too: the step before then bootstraps
      from V of its finite next state).

  Returns:
    (advantages, targets), each float32 [T, ...]; targets = advantages + values.
  """
  deltas = rewards + discount * (1.0 - termination) * next_values - values
  if mask is not None:
    deltas = deltas * mask
  if keep is not None:
    deltas = jnp.where(keep, deltas, 0.0)

  def backward(carry, x):
    delta, d = x
    adv = delta + discount * gae_lambda * (1.0 - d) * carry
    return adv, adv

  _, adv = jax.lax.scan(backward, jnp.zeros_like(deltas[0]), (deltas, done),
                        reverse=True)
  return adv, adv + values


def lookahead_advantages(rewards, values, next_values, termination, done, targets, discount,
                         mask=None, keep=None):
  """brax's (IMPALA's) policy advantages: r_t + discount * v_{t+1} - V(s_t), where v_{t+1}
  is the lambda-return ``targets`` of the next step in the segment, or V(s'_t) where the
  episode or the segment ends there. Unlike GAE the first step's lookahead is not weighted
  by lambda. Arguments as ``gae``'s (``targets`` from it); returns float32 [T, ...]."""
  next_targets = jnp.concatenate([targets[1:], next_values[-1:]], axis=0)
  next_targets = jnp.where(done > 0, next_values, next_targets)
  adv = rewards + discount * (1.0 - termination) * next_targets - values
  adv = adv if mask is None else adv * mask
  return adv if keep is None else jnp.where(keep, adv, 0.0)


def ppo_loss(params, actor_critic, obs, raw_action, old_log_prob, advantages, targets,
             hparams, policy_term=None, term_data=None, entropy_noise=None, weight=None):
  """The PPO objective on one minibatch, to be minimised.

  Args:
    params: {"policy", "value"} parameters.
    actor_critic: ``networks.ActorCritic``.
    obs: normalised observations float32 [N, obs_size].
    raw_action, old_log_prob: from the acting policy, [N, act_size] and [N]: the Gaussian
      sample before the squash and its log-density (the ratio is on it: with tanh, the
      Jacobian cancels).
    advantages, targets: float32 [N].
    hparams: ``PPOHParams`` (clip_eps, value_cost, entropy_cost used here).
    policy_term: optional ``(log_prob [N], old_log_prob [N], term_data[, weight]) ->
      (loss, metrics)`` added to the loss (the generator's controller); None leaves the
      loss as it was. With tanh it gets the env-space log-densities (the raw ones less
      ``networks.tanh_log_det(raw_action)``), as the entropy is the env action's.
    term_data: its per-sample inputs, leaves [N, ...].
    entropy_noise: standard normal float32 [N, act_size], fresh per minibatch: the
      reparameterised sample of the tanh policy's entropy estimate. Unused by "clip".
    weight: optional bool [N], False for a sample left out of every mean (a non-finite
      step); None keeps them all.

  Returns:
    (loss, metrics) with metrics keyed ``ppo/...``.
  """
  mean, log_std = actor_critic.policy.apply(params["policy"], obs)
  log_prob = networks.gaussian_log_prob(mean, log_std, raw_action)
  # Clamped before exp: where the std has shrunk, one update can move a sample's log-density
  # by more than 88, and exp then gives 0 or inf (seen on Hopper, HalfCheetah and Swimmer
  # after 8-25M steps: approx_kl inf from log(0)). Clamped samples get no gradient.
  log_ratio = jnp.clip(log_prob - old_log_prob, -LOG_RATIO_LIMIT, LOG_RATIO_LIMIT)
  ratio = jnp.exp(log_ratio)
  clipped = jnp.clip(ratio, 1.0 - hparams.clip_eps, 1.0 + hparams.clip_eps)
  mean_of = lambda x: masked_mean(x, weight)
  policy_loss = -mean_of(jnp.minimum(ratio * advantages, clipped * advantages))
  values = actor_critic.value.apply(params["value"], obs)
  value_loss = 0.5 * mean_of((values - targets) ** 2)
  squash = actor_critic.policy.action_squash
  entropy = mean_of(networks.policy_entropy(mean, log_std, entropy_noise, squash))
  loss = policy_loss + hparams.value_cost * value_loss - hparams.entropy_cost * entropy
  metrics = {
      "ppo/policy_loss": policy_loss,
      "ppo/value_loss": value_loss,
      "ppo/entropy": entropy,
      "ppo/approx_kl": mean_of((ratio - 1.0) - log_ratio),
      "ppo/clip_fraction": mean_of(jnp.abs(ratio - 1.0) > hparams.clip_eps),
  }
  if policy_term is not None:
    extra = {} if weight is None else {"weight": weight}
    if squash == "tanh":
      log_det = networks.tanh_log_det(raw_action)
      term, term_metrics = policy_term(log_prob - log_det, old_log_prob - log_det, term_data,
                                       **extra)
    else:
      term, term_metrics = policy_term(log_prob, old_log_prob, term_data, **extra)
    loss = loss + term
    metrics.update(term_metrics)
  return loss, metrics
