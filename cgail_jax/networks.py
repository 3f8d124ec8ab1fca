"""Policy and value networks shared by PPO, BC, DAgger and the adversarial trainers.

The policy is a diagonal Gaussian whose mean is an MLP of the normalised observation. Its
standard deviation is either a state-independent learned vector (``std_mode="vector"``, as
in imitation/SB3) or a second head of the same MLP, ``softplus(x) + min_std``
(``std_mode="softplus"``, brax's PPO parametrisation).

How a Gaussian sample x (the "raw" action) becomes the action the environment executes is
``action_squash`` (``SQUASHES``):

* ``"clip"`` (the default): a = clip(x, -1, 1). The log-probability is that of the
  unclipped sample, so PPO's ratio is exact, and BC fits the same Gaussian density to the
  (clipped) expert actions; the env-space density of an action is the Gaussian's at it.
* ``"tanh"`` (brax's PPO): a = tanh(x). PPO's ratio is still taken on x (the Jacobian of
  tanh cancels in it); the density of an env action is the change of variables
  log p(a) = log N(atanh a; mean, std) - sum log(1 - a^2) (``env_log_prob``), and the
  entropy adds E[sum log(1 - tanh(x)^2)], estimated at a reparameterised sample
  (``policy_entropy``), which pulls |mean| back into tanh's linear range. The deterministic
  action is tanh(mean). BC fits the Gaussian to atanh of the clipped expert action.

The squash is a static field of ``GaussianPolicy``; the module's output, (mean, log_std),
is the same either way, so parameters do not depend on it.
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
SQUASHES = ("clip", "tanh")
TANH_EPS = 1e-6
"""Env actions are clipped to [-1 + eps, 1 - eps] before ``atanh`` in the tanh density:
demonstrations from a clip policy can be exactly +-1 (atanh(1 - 1e-6) = 7.25)."""


MIN_STD = 1e-3
"""The policy std's default floor (``GaussianPolicy.min_std``), every recipe's."""


def check_min_std(min_std: float, name: str = "min_std") -> None:
  """Raises ValueError (naming the option ``name``) unless ``min_std`` is a number in (0, 1)."""
  if not (isinstance(min_std, (int, float)) and 0 < min_std < 1):
    raise ValueError(f"{name} must be a number in (0, 1), got {min_std!r}")


def check_init_std(init_std: float | None, min_std: float, name: str = "init_std") -> None:
  """Raises ValueError (naming ``name``) unless ``init_std`` is None or a number above the
  floor ``min_std`` and finite."""
  if init_std is None:
    return
  if not (isinstance(init_std, (int, float)) and math.isfinite(init_std)
          and init_std > min_std):
    raise ValueError(f"{name} must be a number above the std's floor {min_std:g}, "
                     f"got {init_std!r}")


def check_std_mode(std_mode: str, name: str = "std_mode") -> None:
  """Raises ValueError (naming the option ``name``) unless ``std_mode`` is in STD_MODES."""
  if std_mode not in STD_MODES:
    raise ValueError(f"{name} must be one of {STD_MODES}, got {std_mode!r}")


def check_squash(action_squash: str) -> None:
  """Raises ValueError unless ``action_squash`` is one of ``SQUASHES``."""
  if action_squash not in SQUASHES:
    raise ValueError(f"action_squash must be one of {SQUASHES}, got {action_squash!r}")


class GaussianPolicy(nn.Module):
  """Returns (mean, log_std), each float32 [..., action_size].

  ``action_squash`` does not enter the module's computation: it says how its samples map
  to env actions (``env_action``, ``env_log_prob``, ``policy_entropy`` read it from here).
  """

  action_size: int
  hidden_sizes: Sequence[int] = (256, 256)
  activation: str = "swish"
  init_log_std: float = -0.5
  std_mode: str = "vector"
  min_std: float = MIN_STD
  """The std's floor: softplus(x) + min_std for ``std_mode="softplus"``; the learned
  vector is clamped at log(min_std) for ``"vector"``."""
  init_std: float | None = None
  """The std at the start: softplus(x + c) + min_std with c such that a zero head output
  gives it (``"softplus"``), or the vector's initial value in place of ``init_log_std``
  (``"vector"``). None: c = 0, so the start is softplus(0) + min_std and moves with the
  floor (0.694 at the default floor, 0.893 at 0.2), and ``init_log_std``."""
  action_squash: str = "clip"
  out_scale: float = 0.01
  """Variance scale of the output layer's initial weights: 0.01 starts every state near the
  same action distribution; 1.0 is LeCun uniform, brax's PPO networks' init."""

  @nn.compact
  def __call__(self, obs):
    check_squash(self.action_squash)
    check_std_mode(self.std_mode)
    check_init_std(self.init_std, self.min_std)
    if self.std_mode == "softplus":
      out = MLP(self.hidden_sizes, 2 * self.action_size, self.activation,
                out_scale=self.out_scale)(obs)
      mean, pre_std = jnp.split(out, 2, axis=-1)
      if self.init_std is not None:  # c = softplus^-1(init_std - min_std)
        pre_std = pre_std + math.log(math.expm1(self.init_std - self.min_std))
      return mean, jnp.log(jax.nn.softplus(pre_std) + self.min_std)
    mean = MLP(self.hidden_sizes, self.action_size, self.activation,
               out_scale=self.out_scale)(obs)
    init_log_std = self.init_log_std if self.init_std is None else math.log(self.init_std)
    log_std = self.param(
        "log_std", nn.initializers.constant(init_log_std), (self.action_size,))
    log_std = jnp.maximum(log_std, jnp.log(self.min_std))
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


def env_action(raw_action, action_squash: str = "clip"):
  """The action the environment executes, float32 [..., act]: the raw sample clipped to
  [-1, 1] ("clip"; also how expert labels are put into the box) or tanh of it ("tanh")."""
  if action_squash == "tanh":
    return jnp.tanh(raw_action)
  check_squash(action_squash)
  return jnp.clip(raw_action, -1.0, 1.0)


def tanh_log_det(raw_action):
  """sum log(1 - tanh(x)^2) over the last axis, float32 [...]: log |d tanh(x) / dx|.

  Stable for large |x| as 2 (log 2 - x - softplus(-2x)), where 1 - tanh(x)^2 underflows.
  """
  x = raw_action
  return jnp.sum(2.0 * (math.log(2.0) - x - jax.nn.softplus(-2.0 * x)), axis=-1)


def env_log_prob(mean, log_std, action, action_squash: str = "clip"):
  """log-density of env-space actions float32 [..., act] under the policy; float32 [...].

  "clip": the Gaussian's density at ``action`` (the convention the clip policy has always
  used: clipping puts mass on the box's faces, which has no density). "tanh": the change of
  variables, a clipped to [-1 + TANH_EPS, 1 - TANH_EPS] first,
    log N(atanh a; mean, std) - sum log(1 - a^2),
  exact inside that interval; an action on the boundary scores as if at +-(1 - TANH_EPS).
  """
  if action_squash != "tanh":
    check_squash(action_squash)
    return gaussian_log_prob(mean, log_std, action)
  a = jnp.clip(action, -1.0 + TANH_EPS, 1.0 - TANH_EPS)
  # 1 - a^2 = (1 - a)(1 + a): log1p keeps its relative precision next to +-1.
  log_det = jnp.sum(jnp.log1p(-a) + jnp.log1p(a), axis=-1)
  return gaussian_log_prob(mean, log_std, jnp.arctanh(a)) - log_det


def raw_target(action, action_squash: str = "clip"):
  """The raw (pre-squash) action an env action float32 [..., act] comes from: the action
  clipped to [-1, 1] ("clip", BC's target), atanh of it clipped to [-1 + TANH_EPS,
  1 - TANH_EPS] ("tanh")."""
  if action_squash == "tanh":
    return jnp.arctanh(jnp.clip(action, -1.0 + TANH_EPS, 1.0 - TANH_EPS))
  return env_action(action, action_squash)


def policy_entropy(mean, log_std, noise=None, action_squash: str = "clip"):
  """Entropy of the env-action distribution, summed over the last axis; float32 [...].

  "clip": the Gaussian's (``gaussian_entropy``; ``mean`` and ``noise`` unused). "tanh": the
  Gaussian's plus E[sum log(1 - tanh(x)^2)], estimated at one reparameterised sample
  x = mean + std * noise per row, so gradients reach mean and log_std (brax's estimate).
  ``noise``: standard normal float32 [..., act], fresh for every loss evaluation.
  """
  if action_squash != "tanh":
    check_squash(action_squash)
    return gaussian_entropy(log_std)
  if noise is None:
    raise ValueError("the tanh policy's entropy needs standard normal noise "
                     "shaped like the mean")
  return gaussian_entropy(log_std) + tanh_log_det(mean + jnp.exp(log_std) * noise)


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
                      activation: str = "swish", std_mode: str = "vector",
                      action_squash: str = "clip",
                      policy_out_scale: float = 0.01,
                      min_std: float = MIN_STD,
                      init_std: float | None = None) -> ActorCritic:
  check_squash(action_squash)
  check_min_std(min_std)
  check_init_std(init_std, min_std)
  return ActorCritic(
      policy=GaussianPolicy(action_size, tuple(policy_hidden), activation,
                            std_mode=std_mode, action_squash=action_squash,
                            out_scale=policy_out_scale, min_std=min_std,
                            init_std=init_std),
      value=ValueNetwork(tuple(value_hidden), activation),
  )
