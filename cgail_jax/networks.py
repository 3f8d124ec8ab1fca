"""Policy and value networks shared by PPO, BC, DAgger and the adversarial trainers.

The policy is a diagonal Gaussian whose mean is an MLP of the normalised observation. Its
standard deviation is either a state-independent learned vector (``std_mode="vector"``, as
in imitation/SB3) or a second head of the same MLP, ``softplus(x) + min_std``
(``std_mode="softplus"``, brax's PPO parametrisation, without brax's tanh squashing).
Sampled actions are clipped to the action box [-1, 1] before they reach the environment;
the log-probability is that of the unclipped sample, so PPO's ratio is exact, and BC fits
the same density to the (clipped) expert actions.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

LOG_2PI = math.log(2.0 * math.pi)


class MLP(nn.Module):
  """A feed-forward network: hidden layers with ``activation``, then a linear layer."""

  hidden_sizes: Sequence[int]
  out_size: int
  activation: str = "swish"
  out_scale: float = 1.0

  @nn.compact
  def __call__(self, x):
    act = getattr(nn, self.activation)
    for size in self.hidden_sizes:
      x = act(nn.Dense(size, kernel_init=nn.initializers.lecun_uniform())(x))
    return nn.Dense(
        self.out_size,
        kernel_init=nn.initializers.variance_scaling(
            self.out_scale, "fan_in", "uniform"))(x)


STD_MODES = ("vector", "softplus")


class GaussianPolicy(nn.Module):
  """Returns (mean, log_std), each float32 [..., action_size]."""

  action_size: int
  hidden_sizes: Sequence[int] = (256, 256)
  activation: str = "swish"
  init_log_std: float = -0.5
  std_mode: str = "vector"
  min_std: float = 1e-3

  @nn.compact
  def __call__(self, obs):
    if self.std_mode == "softplus":
      out = MLP(self.hidden_sizes, 2 * self.action_size, self.activation,
                out_scale=0.01)(obs)
      mean, pre_std = jnp.split(out, 2, axis=-1)
      return mean, jnp.log(jax.nn.softplus(pre_std) + self.min_std)
    if self.std_mode != "vector":
      raise ValueError(f"std_mode must be one of {STD_MODES}, got {self.std_mode!r}")
    mean = MLP(self.hidden_sizes, self.action_size, self.activation, out_scale=0.01)(obs)
    log_std = self.param(
        "log_std", nn.initializers.constant(self.init_log_std), (self.action_size,))
    return mean, jnp.broadcast_to(log_std, mean.shape)


class ValueNetwork(nn.Module):
  """Returns V(s), float32 [...]."""

  hidden_sizes: Sequence[int] = (256, 256)
  activation: str = "swish"

  @nn.compact
  def __call__(self, obs):
    return MLP(self.hidden_sizes, 1, self.activation)(obs)[..., 0]


def gaussian_log_prob(mean, log_std, action):
  """log N(action; mean, exp(log_std)^2), summed over the last axis. float32 [...]"""
  z = (action - mean) * jnp.exp(-log_std)
  return jnp.sum(-0.5 * z * z - log_std - 0.5 * LOG_2PI, axis=-1)


def gaussian_entropy(log_std):
  """Entropy of the diagonal Gaussian, summed over the last axis. float32 [...]"""
  return jnp.sum(log_std + 0.5 * (1.0 + LOG_2PI), axis=-1)


def sample_action(key, mean, log_std):
  """Draws raw (unclipped) actions; clip with ``env_action`` before stepping."""
  return mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape, mean.dtype)


def env_action(raw_action):
  """The action the environment executes: the raw sample clipped to [-1, 1]."""
  return jnp.clip(raw_action, -1.0, 1.0)


@dataclasses.dataclass(frozen=True)
class ActorCritic:
  """The two modules of an agent. Static: sizes fix the compiled program."""

  policy: GaussianPolicy
  value: ValueNetwork

  def init(self, key, observation_size: int):
    k_pi, k_v = jax.random.split(key)
    dummy = jnp.zeros((1, observation_size))
    return {
        "policy": self.policy.init(k_pi, dummy),
        "value": self.value.init(k_v, dummy),
    }


def make_actor_critic(action_size: int,
                      policy_hidden: Sequence[int] = (256, 256),
                      value_hidden: Sequence[int] = (256, 256),
                      activation: str = "swish", std_mode: str = "vector") -> ActorCritic:
  return ActorCritic(
      policy=GaussianPolicy(action_size, tuple(policy_hidden), activation,
                            std_mode=std_mode),
      value=ValueNetwork(tuple(value_hidden), activation),
  )
