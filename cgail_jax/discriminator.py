"""Discriminators for GAIL, controlled GAIL and AIRL, their losses and the rewards they give.

Convention (as in HumanCompatibleAI imitation): the discriminator outputs a logit l(s, a)
and D = sigmoid(l) is the probability that (s, a) came from the **expert**; training
pushes D towards 1 on expert samples and towards 0 on the policy's. The paper (eq. 2)
writes D for the probability of the *generated* sample; the two are D_paper = 1 - D, and
the controller's term is symmetric under that swap.

Loss (minimised), over a policy batch P and an expert batch E:

    BCE = mean_E[-log D] + mean_P[-log(1 - D)]
    control = k/2 * (mean_E[(D - 1/2)^2] + mean_P[(D - 1/2)^2])

``control`` is the paper's eq. 31: adding -k/2 D^2 + k/2 D to the maximised objective on
both batches equals adding k/2 (D - 1/2)^2 - k/8 to the minimised loss, so the feedback on
each D is u1 = -k (D - 1/2) (eq. 18). k = 0 is GAIL exactly (the term is multiplied by k).

Generator rewards: GAIL's is -log(1 - D) = softplus(l), positive and increasing in D.
AIRL's logit is f(s, a, s') - log pi(a|s) with f = g(s, a) + gamma (1 - terminal) h(s')
- h(s); the generator trains on the shaped reward f. f is signed: where it is mostly
negative, an episode that ends early (the agent fell) pays more than one that goes on
(Kostrikov et al. 2019, "Discriminator-Actor-Critic", on this bias of terminal states), so
AIRL trains on fixed-horizon episodes by default (``RunConfig.fixed_horizon``), as
HumanCompatibleAI imitation's AIRL does on the seals tasks.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from cgail_jax import networks
from cgail_jax.normalization import RunningStats

ALGOS = ("gail", "airl")


class Batch(NamedTuple):
  """State-action samples for the discriminator, [N, ...]."""

  obs: jnp.ndarray        # float32 [N, obs_size], raw
  action: jnp.ndarray     # float32 [N, act_size], what the env executed (in [-1, 1])
  next_obs: jnp.ndarray   # float32 [N, obs_size], raw
  terminal: jnp.ndarray   # float32 [N], 1 where next_obs is terminal
  log_pi: jnp.ndarray     # float32 [N], log pi(action | obs) under the current policy (AIRL)


def controlled_loss(expert_logits, policy_logits, k):
  """BCE plus the paper's controller on both batches. Returns (loss, metrics).

  Args:
    expert_logits: float32 [Ne]; policy_logits: float32 [Np]; k: traced scalar >= 0.
  """
  bce_expert = jnp.mean(-jax.nn.log_sigmoid(expert_logits))
  bce_policy = jnp.mean(-jax.nn.log_sigmoid(-policy_logits))
  d_expert = jax.nn.sigmoid(expert_logits)
  d_policy = jax.nn.sigmoid(policy_logits)
  control = 0.5 * k * (jnp.mean((d_expert - 0.5) ** 2) + jnp.mean((d_policy - 0.5) ** 2))
  bce = bce_expert + bce_policy
  metrics = {
      "disc/bce": bce,
      "disc/control": control,
      "disc/expert_D": jnp.mean(d_expert),
      "disc/policy_D": jnp.mean(d_policy),
      "disc/expert_acc": jnp.mean(expert_logits > 0),
      "disc/policy_acc": jnp.mean(policy_logits < 0),
      "disc/abs_D_minus_half": 0.5 * (jnp.mean(jnp.abs(d_expert - 0.5))
                                      + jnp.mean(jnp.abs(d_policy - 0.5))),
  }
  return bce + control, metrics


def gail_reward(logits):
  """-log(1 - D) = softplus(logit): the GAIL generator's reward, float32 [...]."""
  return jax.nn.softplus(logits)


class _GailNet(nn.Module):
  hidden: Sequence[int]
  activation: str

  @nn.compact
  def __call__(self, obs, action):
    return networks.MLP(self.hidden, 1, self.activation)(
        jnp.concatenate([obs, action], -1))[..., 0]


class _AirlNet(nn.Module):
  """g(s, a) and the shaping potential h(s)."""

  hidden: Sequence[int]
  activation: str

  def setup(self):
    self.g = networks.MLP(self.hidden, 1, self.activation)
    self.h = networks.MLP(self.hidden, 1, self.activation)

  def __call__(self, obs, action, next_obs, terminal, discount):
    g = self.g(jnp.concatenate([obs, action], -1))[..., 0]
    return g + discount * (1.0 - terminal) * self.h(next_obs)[..., 0] - self.h(obs)[..., 0]


@dataclasses.dataclass(frozen=True)
class Discriminator:
  """A GAIL or AIRL discriminator. Static; its parameters live in the training state.

  Inputs are normalised with ``obs_stats`` (fixed: the demonstrations' statistics).
  """

  algo: str = "gail"
  hidden: Sequence[int] = (256, 256)
  activation: str = "relu"

  def __post_init__(self):
    if self.algo not in ALGOS:
      raise ValueError(f"unknown discriminator {self.algo!r}; valid: {', '.join(ALGOS)}")

  @property
  def module(self) -> nn.Module:
    net = _GailNet if self.algo == "gail" else _AirlNet
    return net(tuple(self.hidden), self.activation)

  def init(self, key, obs_size: int, act_size: int) -> Any:
    obs, act = jnp.zeros((1, obs_size)), jnp.zeros((1, act_size))
    if self.algo == "gail":
      return self.module.init(key, obs, act)
    return self.module.init(key, obs, act, obs, jnp.zeros((1,)), 0.99)

  def shaped(self, params, obs_stats: RunningStats, batch: Batch, discount):
    """GAIL: the logit l(s, a). AIRL: f(s, a, s'). float32 [N]."""
    obs = obs_stats.normalize(batch.obs)
    if self.algo == "gail":
      return self.module.apply(params, obs, batch.action)
    return self.module.apply(params, obs, batch.action, obs_stats.normalize(batch.next_obs),
                             batch.terminal, discount)

  def logits(self, params, obs_stats, batch: Batch, discount):
    """The logit of D(expert | sample), float32 [N]."""
    f = self.shaped(params, obs_stats, batch, discount)
    return f if self.algo == "gail" else f - batch.log_pi

  def reward(self, params, obs_stats, batch: Batch, discount):
    """The generator's reward for each sample, float32 [N]."""
    f = self.shaped(params, obs_stats, batch, discount)
    return gail_reward(f) if self.algo == "gail" else f
