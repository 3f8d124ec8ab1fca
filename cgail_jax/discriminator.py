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
INPUT_KINDS = ("state_action", "state")  # what the discriminator sees of a sample


class Batch(NamedTuple):
  """State-action samples for the discriminator, [N, ...]."""

  obs: jnp.ndarray        # float32 [N, obs_size], raw
  action: jnp.ndarray     # float32 [N, act_size], what the env executed (in [-1, 1])
  next_obs: jnp.ndarray   # float32 [N, obs_size], raw
  terminal: jnp.ndarray   # float32 [N], 1 where next_obs is terminal
  log_pi: jnp.ndarray     # float32 [N], log pi(action | obs) under the current policy (AIRL)


CAP_TOLERANCE = 0.01  # |D - D*| under which a sample counts as held at the cap


def d_cap(k):
  """D*(k) = 1/4 + sqrt(1/16 + 1/k), the expert-side minimiser of -log D + k/2 (D - 1/2)^2
  for k > 2 (the policy side's is 1 - D*): where the discriminator separates the batches,
  the controller holds every expert sample there and every policy sample at 1 - D*, so
  GAIL's reward -log(1 - D) bottoms out at -log D*. For k <= 2 the minimiser lies at D >= 1
  (no interior optimum, no cap): NaN. float32, k's shape."""
  k = jnp.asarray(k, jnp.float32)
  return jnp.where(k > 2, 0.25 + jnp.sqrt(0.0625 + 1.0 / jnp.maximum(k, 2.0)), jnp.nan)


def controlled_loss(expert_logits, policy_logits, k):
  """BCE plus the paper's controller on both batches. Returns (loss, metrics).

  Besides the loss's parts, the metrics hold the controller's diagnostics: the std of D over
  each batch, and the share of each batch held at the cap (``d_cap``; within
  ``CAP_TOLERANCE`` of D* on the expert batch, of 1 - D* on the policy's; 0 where k <= 2).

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
      "disc/expert_D_std": jnp.std(d_expert),
      "disc/policy_D_std": jnp.std(d_policy),
      **at_cap(d_expert, d_policy, k),
  }
  return bce + control, metrics


def at_cap(d_expert, d_policy, k) -> dict:
  """The shares of expert samples within ``CAP_TOLERANCE`` of D*(k) and of policy samples
  within it of 1 - D*(k) (``d_cap``), float32 []; both 0 where k <= 2."""
  cap = d_cap(k)
  share = lambda d, target: jnp.where(
      k > 2, jnp.mean(jnp.abs(d - jnp.nan_to_num(target)) < CAP_TOLERANCE), 0.0)
  return {"disc/expert_at_cap": share(d_expert, cap),
          "disc/policy_at_cap": share(d_policy, 1.0 - cap)}


def gail_reward(logits):
  """-log(1 - D) = softplus(logit): the GAIL generator's reward, float32 [...]."""
  return jax.nn.softplus(logits)


REWARDS = ("positive", "logit")
"""GAIL's generator reward: "positive", -log(1 - D) (always > 0, so on a terminating task it
pays for surviving); "logit", log D - log(1 - D) (0 at D = 1/2: with fixed-horizon
episodes it pays neither for falling nor for merely surviving)."""


def gradient_penalty(grad_norms, target):
  """mean((||grad|| - target)^2) over a batch of per-sample gradient norms float32 [N];
  target 0 is the zero-centred penalty, 1 WGAN-GP's."""
  return jnp.mean((grad_norms - target) ** 2)


def _net_input(obs, action, state_only: bool):
  return obs if state_only else jnp.concatenate([obs, action], -1)


class _GailNet(nn.Module):
  hidden: Sequence[int]
  activation: str
  state_only: bool = False

  @nn.compact
  def __call__(self, obs, action):
    return networks.MLP(self.hidden, 1, self.activation)(
        _net_input(obs, action, self.state_only))[..., 0]


class _AirlNet(nn.Module):
  """g(s, a) (or g(s), state-only) and the shaping potential h(s)."""

  hidden: Sequence[int]
  activation: str
  state_only: bool = False

  def setup(self):
    self.g = networks.MLP(self.hidden, 1, self.activation)
    self.h = networks.MLP(self.hidden, 1, self.activation)

  def __call__(self, obs, action, next_obs, terminal, discount):
    g = self.g(_net_input(obs, action, self.state_only))[..., 0]
    return g + discount * (1.0 - terminal) * self.h(next_obs)[..., 0] - self.h(obs)[..., 0]


@dataclasses.dataclass(frozen=True)
class Discriminator:
  """A GAIL or AIRL discriminator. Static; its parameters live in the training state.

  Observations are normalised with ``obs_stats`` (the demonstrations' fixed statistics, or
  running ones over both batches), actions with ``act_stats`` where given. ``input_kind``
  "state" drops the action: D(s) (AIRL: g(s)), so the policy's action noise, which
  deterministic demos lack, is not what tells the two batches apart.
  """

  algo: str = "gail"
  hidden: Sequence[int] = (256, 256)
  activation: str = "relu"
  input_kind: str = "state_action"

  def __post_init__(self):
    if self.algo not in ALGOS:
      raise ValueError(f"unknown discriminator {self.algo!r}; valid: {', '.join(ALGOS)}")
    if self.input_kind not in INPUT_KINDS:
      raise ValueError(f"unknown discriminator input {self.input_kind!r}; valid: "
                       f"{', '.join(INPUT_KINDS)}")

  @property
  def state_only(self) -> bool:
    return self.input_kind == "state"

  @property
  def module(self) -> nn.Module:
    net = _GailNet if self.algo == "gail" else _AirlNet
    return net(tuple(self.hidden), self.activation, self.state_only)

  def init(self, key, obs_size: int, act_size: int) -> Any:
    obs, act = jnp.zeros((1, obs_size)), jnp.zeros((1, act_size))
    if self.algo == "gail":
      return self.module.init(key, obs, act)
    return self.module.init(key, obs, act, obs, jnp.zeros((1,)), 0.99)

  def inputs(self, obs_stats: RunningStats, batch: Batch, act_stats: RunningStats | None = None):
    """The network's inputs (obs, action, next_obs), normalised: observations by
    ``obs_stats``, actions by ``act_stats`` (None: raw, already in [-1, 1])."""
    act = batch.action if act_stats is None else act_stats.normalize(batch.action)
    return obs_stats.normalize(batch.obs), act, obs_stats.normalize(batch.next_obs)

  def apply(self, params, obs, action, next_obs, terminal, discount):
    """GAIL: the logit l(s, a). AIRL: f(s, a, s'). On normalised inputs; float32 [N]."""
    if self.algo == "gail":
      return self.module.apply(params, obs, action)
    return self.module.apply(params, obs, action, next_obs, terminal, discount)

  def shaped(self, params, obs_stats: RunningStats, batch: Batch, discount, act_stats=None):
    """GAIL: the logit l(s, a). AIRL: f(s, a, s'). float32 [N]."""
    return self.apply(params, *self.inputs(obs_stats, batch, act_stats), batch.terminal,
                      discount)

  def logits(self, params, obs_stats, batch: Batch, discount, act_stats=None):
    """The logit of D(expert | sample), float32 [N]."""
    f = self.shaped(params, obs_stats, batch, discount, act_stats)
    return f if self.algo == "gail" else f - batch.log_pi

  def reward(self, params, obs_stats, batch: Batch, discount, act_stats=None,
             kind: str = "positive"):
    """The generator's reward for each sample, float32 [N] (``kind``: ``REWARDS``, GAIL's)."""
    f = self.shaped(params, obs_stats, batch, discount, act_stats)
    if self.algo == "airl" or kind == "logit":
      return f
    return gail_reward(f)

  def input_grad_norms(self, params, obs_stats, expert: Batch, policy: Batch, discount, key,
                       act_stats=None):
    """||d f / d input|| at points on the lines between paired expert and policy samples
    (normalised inputs, a uniform mix per pair): the gradient penalty's argument, float32
    [N]. For AIRL f is the shaped reward, log pi excluded."""
    e, p = self.inputs(obs_stats, expert, act_stats), self.inputs(obs_stats, policy, act_stats)
    mix = jax.random.uniform(key, expert.terminal.shape)[:, None]
    points = [mix * a + (1 - mix) * b for a, b in zip(e, p)]
    terminal = jnp.where(mix[:, 0] > 0.5, expert.terminal, policy.terminal)

    def f_sum(obs, action, next_obs):
      return jnp.sum(self.apply(params, obs, action, next_obs, terminal, discount))

    argnums = (0,) if self.state_only else (0, 1)  # the inputs f depends on
    argnums = argnums + ((2,) if self.algo == "airl" else ())
    grads = jax.grad(f_sum, argnums=argnums)(*points)
    return jnp.sqrt(sum(jnp.sum(g ** 2, axis=-1) for g in grads))
