"""Behavioural cloning: maximum likelihood of the expert's actions under PPO's policy.

The learner is the same ``networks.GaussianPolicy`` (same ``policy_hidden`` and
``activation``) that PPO trains, so ``BCState.params`` is a drop-in for
``TrainState.params["policy"]`` and ``BCState.obs_stats`` for ``TrainState.obs_stats``
(see ``warm_start``). Observations are normalised by statistics computed once from the
demonstrations and held fixed while cloning.

The objective on a minibatch (to be minimised, as in ``imitation``'s BC) is

  mean_i[-log pi(a_i | s_i)] - entropy_weight * H[pi] + l2_weight * sum_kernels ||W||^2

with ``a_i`` the expert action clipped to the action box [-1, 1]. With the tanh policy
(``action_squash="tanh"``) the Gaussian's NLL is taken at atanh(a_i) (a_i clipped to
[-1 + eps, 1 - eps], ``networks.raw_target``): the env-space NLL differs from it by
sum log(1 - a_i^2), which does not depend on the parameters, so both have the same
minimiser and gradient; H is the Gaussian's in either case (a regulariser of its std).
The scalars live in ``BCHParams`` and are traced, so ``jax.vmap`` sweeps them (and seeds)
in one program.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from cgail_jax import evaluation, networks
from cgail_jax.data import demos
from cgail_jax.normalization import RunningStats
from cgail_jax.ppo import PPOConfig
from cgail_jax.step import scan_steps


@dataclasses.dataclass(frozen=True)
class BCConfig:
  """Sizes and switches: static, they fix the compiled program.

  The network defaults are PPO's, so a BC policy warm-starts a default PPO learner.
  """

  batch_size: int = 256
  """Demonstration transitions per gradient step (drawn uniformly, with replacement)."""
  policy_hidden: Sequence[int] = PPOConfig.policy_hidden
  """Hidden sizes of the policy mean MLP; ``()`` makes the mean linear in the obs."""
  activation: str = PPOConfig.activation
  """Name of a ``flax.linen`` activation."""
  policy_std: str = PPOConfig.policy_std
  """The policy's std parametrisation (``networks.STD_MODES``), as PPO's."""
  policy_min_std: float = PPOConfig.policy_min_std
  """The policy std's floor, as PPO's."""
  policy_init_std: float | None = PPOConfig.policy_init_std
  """The policy's starting std, as PPO's."""
  action_squash: str = PPOConfig.action_squash
  """How the policy's samples become env actions (``networks.SQUASHES``), as PPO's."""
  normalize_observations: bool = True
  """Normalise observations by the demonstrations' mean and std (else leave them raw)."""

  @classmethod
  def from_ppo(cls, ppo_config: PPOConfig, **overrides) -> "BCConfig":
    """The BC config whose policy network is ``ppo_config``'s (for a warm start). BC
    normalises by the demos' statistics whatever PPO's ``normalize_observations`` (which
    only says whether PPO goes on updating the statistics it is given)."""
    kwargs = dict(policy_hidden=tuple(ppo_config.policy_hidden),
                  activation=ppo_config.activation, policy_std=ppo_config.policy_std,
                  policy_min_std=ppo_config.policy_min_std,
                  policy_init_std=ppo_config.policy_init_std,
                  action_squash=ppo_config.action_squash)
    return cls(**{**kwargs, **overrides})

  def validate(self) -> None:
    if self.batch_size < 1:
      raise ValueError(f"batch_size must be >= 1, got {self.batch_size}")
    if any(int(h) < 1 for h in self.policy_hidden):
      raise ValueError(f"policy_hidden sizes must be >= 1, got {tuple(self.policy_hidden)}")
    networks.check_std_mode(self.policy_std, "policy_std")
    networks.check_min_std(self.policy_min_std, "policy_min_std")
    networks.check_init_std(self.policy_init_std, self.policy_min_std, "policy_init_std")
    networks.check_squash(self.action_squash)
    if not callable(getattr(nn, self.activation, None)):
      raise ValueError(f"activation {self.activation!r} is not a flax.linen activation "
                       "(e.g. 'swish', 'tanh', 'relu')")


@struct.dataclass
class BCHParams:
  """Scalars users sweep: traced, so ``jax.vmap`` runs a grid of them in one program."""

  learning_rate: Any = 1e-3
  entropy_weight: Any = 1e-3  # imitation's BC default
  l2_weight: Any = 0.0

  def as_arrays(self) -> "BCHParams":
    return BCHParams(*(jnp.asarray(v, jnp.float32) for v in dataclasses.astuple(self)))


@struct.dataclass
class BCState:
  """Everything a BC step reads and writes, except the random key."""

  params: Any               # GaussianPolicy variables: PPO's TrainState.params["policy"]
  opt_state: Any            # optax.scale_by_adam state
  obs_stats: RunningStats   # of the demonstrations, fixed while cloning
  step: jnp.ndarray         # int32 [], gradient steps taken


def kernel_l2(params) -> jnp.ndarray:
  """Sum of squared entries of every Dense ``kernel`` (biases and log_std excluded).

  float32 []."""
  leaves = jax.tree_util.tree_flatten_with_path(params)[0]
  return sum((jnp.sum(jnp.square(x)) for path, x in leaves
              if getattr(path[-1], "key", None) == "kernel"), jnp.zeros(()))


def bc_loss(params, policy: networks.GaussianPolicy, obs, action, hparams: BCHParams):
  """The BC objective on one minibatch, to be minimised.

  Args:
    params: GaussianPolicy variables.
    policy: the ``networks.GaussianPolicy`` module.
    obs: normalised observations float32 [B, obs_size].
    action: expert actions float32 [B, act_size]; clipped to [-1, 1] here.
    hparams: ``BCHParams`` (entropy_weight, l2_weight used here).

  Returns:
    (loss, metrics) with metrics keyed ``bc/...``; with tanh ``bc/nll`` is the Gaussian's
    at atanh(a), without the constant Jacobian term (module docstring).
  """
  mean, log_std = policy.apply(params, obs)
  squash = policy.action_squash
  target = networks.env_action(action)  # the expert's action, put into the box
  raw = networks.raw_target(action, squash)
  nll = -jnp.mean(networks.gaussian_log_prob(mean, log_std, raw))
  entropy = jnp.mean(networks.gaussian_entropy(log_std))
  l2 = kernel_l2(params)
  loss = nll - hparams.entropy_weight * entropy + hparams.l2_weight * l2
  metrics = {
      "bc/loss": loss,
      "bc/nll": nll,
      "bc/entropy": entropy,
      "bc/l2": l2,
      "bc/mse": jnp.mean(jnp.sum((networks.env_action(mean, squash) - target) ** 2,
                                 axis=-1)),
      "bc/std": jnp.mean(jnp.exp(log_std)),
  }
  return loss, metrics


def demo_obs_stats(obs, normalize: bool = True) -> RunningStats:
  """Statistics of demonstration observations float32 [N, obs_size] (identity-like
  mean 0, var 1 when not ``normalize``)."""
  stats = RunningStats.create(obs.shape[-1])
  return stats.update(obs) if normalize else stats


@dataclasses.dataclass(frozen=True)
class BC:
  """Static parts of a BC learner: config and networks. Methods are pure and jittable."""

  config: BCConfig
  actor_critic: networks.ActorCritic  # only ``.policy`` is trained; kept for policy_fn

  @classmethod
  def create(cls, config: BCConfig, action_size: int) -> "BC":
    config.validate()
    ac = networks.make_actor_critic(action_size, tuple(config.policy_hidden),
                                    activation=config.activation,
                                    std_mode=config.policy_std,
                                    action_squash=config.action_squash,
                                    min_std=config.policy_min_std,
                                    init_std=config.policy_init_std)
    return cls(config, ac)

  @property
  def policy(self) -> networks.GaussianPolicy:
    return self.actor_critic.policy

  @property
  def optimizer(self) -> optax.GradientTransformation:
    # The learning rate is traced (hparams), applied in ``update``.
    return optax.scale_by_adam()

  def init(self, key, expert_data: demos.ExpertData) -> BCState:
    """Fresh policy parameters and optimiser; observation statistics of the demos."""
    obs_size = expert_data.obs.shape[-1]
    params = self.policy.init(key, jnp.zeros((1, obs_size)))
    return self.init_from(params, demo_obs_stats(expert_data.obs,
                                                 self.config.normalize_observations))

  def init_from(self, params, obs_stats: RunningStats) -> BCState:
    """A state around given policy params and statistics (e.g. to fine-tune an expert)."""
    return BCState(params=params, opt_state=self.optimizer.init(params),
                   obs_stats=obs_stats, step=jnp.zeros((), jnp.int32))

  def update(self, hparams: BCHParams, state: BCState, obs, action):
    """One Adam step on a minibatch of raw obs float32 [B, obs] and expert actions
    [B, act]. Returns (state, metrics)."""
    grads, metrics = jax.grad(bc_loss, has_aux=True)(
        state.params, self.policy, state.obs_stats.normalize(obs), action, hparams)
    updates, opt_state = self.optimizer.update(grads, state.opt_state, state.params)
    params = jax.tree.map(lambda p, u: p - hparams.learning_rate * u, state.params, updates)
    return state.replace(params=params, opt_state=opt_state, step=state.step + 1), metrics

  def train_step(self, hparams: BCHParams, state: BCState, key,
                 expert_data: demos.ExpertData):
    """One minibatch of ``batch_size`` demo transitions, one step. Returns (state, metrics)."""
    batch = demos.sample(expert_data, key, self.config.batch_size)
    return self.update(hparams, state, batch.obs, batch.action)

  def train_steps(self, hparams: BCHParams, state: BCState, key,
                  expert_data: demos.ExpertData, num_steps: int):
    """``num_steps`` (static) train steps as one ``lax.scan``.

    Returns (state, metrics with leaves float32 [num_steps]).
    """
    step = lambda h, s, k: self.train_step(h, s, k, expert_data)
    return scan_steps(step, num_steps)(hparams, state, key)

  def mean_action(self, state: BCState, obs):
    """The learner's deterministic env action for raw obs float32 [..., obs] -> [..., act]."""
    mean, _ = self.policy.apply(state.params, state.obs_stats.normalize(obs))
    return networks.env_action(mean, self.policy.action_squash)

  def policy_fn(self, state: BCState, deterministic: bool = True) -> evaluation.PolicyFn:
    """``policy_fn(obs [B, obs], key) -> env action [B, act]`` for ``evaluation``."""
    return evaluation.gaussian_policy_fn(self.actor_critic, state.params, state.obs_stats,
                                         deterministic)


def warm_start(train_state, bc_state: BCState):
  """``train_state`` (PPO's ``TrainState``) with the cloned policy and its statistics.

  The value network and optimiser state are kept: call it on a fresh PPO state. PPO
  then merges its rollouts into the demo statistics (their count is the number of demo
  transitions).
  """
  params = dict(train_state.params, policy=bc_state.params)
  return train_state.replace(params=params, obs_stats=bc_state.obs_stats)
