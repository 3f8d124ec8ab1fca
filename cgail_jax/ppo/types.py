"""PPO's configuration, hyper-parameters, state and transition records."""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple, Sequence

import jax.numpy as jnp
from flax import struct

from cgail_jax import networks
from cgail_jax.normalization import OBS_CLIP, RunningStats


TRUNCATIONS = ("bootstrap", "mask")
ADVANTAGE_ESTIMATORS = ("gae", "lookahead")


@dataclasses.dataclass(frozen=True)
class PPOConfig:
  """Sizes and switches: static, they fix the compiled program.

  One iteration collects ``num_unrolls`` segments of ``unroll_length`` steps from each of
  ``num_envs`` environments, i.e. ``num_unrolls * unroll_length * num_envs`` env steps,
  then runs ``num_epochs`` passes of ``num_minibatches`` clipped-surrogate updates over
  the ``num_unrolls * num_envs`` segments.
  """

  num_envs: int = 4096
  unroll_length: int = 5
  num_unrolls: int = 16
  num_minibatches: int = 32
  num_epochs: int = 4
  policy_hidden: Sequence[int] = (32, 32, 32, 32)
  value_hidden: Sequence[int] = (256, 256, 256, 256, 256)
  activation: str = "swish"
  policy_std: str = "vector"
  """How the policy's std is parametrised: ``networks.STD_MODES``."""
  policy_min_std: float = networks.MIN_STD
  """The policy std's floor (``networks.GaussianPolicy.min_std``)."""
  policy_init_std: float | None = None
  """The policy's starting std (``networks.GaussianPolicy.init_std``; None: softplus(0) +
  the floor, or the vector's ``init_log_std``)."""
  action_squash: str = "clip"
  """How a Gaussian sample becomes an env action: "clip" to [-1, 1], or "tanh" (brax's,
  with the tanh log-det-Jacobian in the entropy): ``networks.SQUASHES``."""
  advantages_per_epoch: bool = False
  """Recompute GAE and value targets with the current value network before every epoch;
  False: once per iteration, before the epochs."""
  advantages_per_minibatch: bool = False
  """Recompute them for every minibatch, as brax's PPO does: minibatches are then whole
  ``unroll_length`` segments (not single steps) and GAE runs inside each one."""
  truncation: str = "bootstrap"
  """At a time-limit step: "bootstrap" (the TD error uses V of the true next state) or
  "mask" (brax's: the step's TD error is zeroed, so it adds nothing to the value target
  or the advantages): ``TRUNCATIONS``."""
  advantage_estimator: str = "gae"
  """The policy's advantages: "gae" (GAE(lambda)) or "lookahead" (brax's:
  r + discount * lambda-return of the next step - V, ``losses.lookahead_advantages``); the
  value targets are the lambda-returns either way: ``ADVANTAGE_ESTIMATORS``."""
  adam_eps: float = 1e-5
  """Adam's epsilon (brax's PPO: optax.adam's default, 1e-8)."""
  policy_out_scale: float = 0.01
  """Initial scale of the policy's output layer (``networks.GaussianPolicy.out_scale``;
  brax's PPO: 1.0, LeCun uniform)."""
  normalize_advantages: bool = True
  normalize_observations: bool = True
  """Merge every rollout into the observation statistics the networks normalise by; False:
  keep the statistics the state starts with (raw observations from a fresh state, the
  demos' after a BC warm start)."""
  fresh_resets: bool = False
  """Draw every env's restart state anew before each rollout (one batched reset per
  iteration), so automatic resets start from fresh random states; False: each env restarts
  from its own first initial state, brax's AutoResetWrapper convention."""
  staggered_starts: bool = False
  """Start each env's first episode at a random step of the time limit (its episode
  counter drawn uniformly below the limit), so time-limit restarts spread over every
  iteration; False: every env starts at step 0, and on a task that never terminates all
  restart in the same iteration, leaving most rollouts without a step near a reset."""
  obs_clip: float | None = OBS_CLIP
  """Normalised observations are clipped to [-obs_clip, obs_clip] wherever PPO reads them
  (rollout, value targets, update, AIRL's log pi; ``evaluation.gaussian_policy_fn`` takes it
  too); None: not clipped, as brax's PPO. Expert files record it and ``experts.Expert``
  uses it; BC and the discriminator normalise their own inputs with the default."""

  @property
  def steps_per_iteration(self) -> int:
    return self.num_unrolls * self.unroll_length * self.num_envs

  def validate(self) -> None:
    segments = self.num_unrolls * self.num_envs
    if segments % self.num_minibatches:
      raise ValueError(
          f"num_unrolls * num_envs = {segments} is not divisible by "
          f"num_minibatches = {self.num_minibatches}")
    if self.advantages_per_epoch and self.advantages_per_minibatch:
      raise ValueError("advantages_per_epoch and advantages_per_minibatch exclude each other")
    if self.truncation not in TRUNCATIONS:
      raise ValueError(f"truncation must be one of {', '.join(TRUNCATIONS)}, "
                       f"got {self.truncation!r}")
    if self.advantage_estimator not in ADVANTAGE_ESTIMATORS:
      raise ValueError(f"advantage_estimator must be one of {', '.join(ADVANTAGE_ESTIMATORS)}"
                       f", got {self.advantage_estimator!r}")
    if not self.adam_eps > 0:
      raise ValueError(f"adam_eps must be > 0, got {self.adam_eps}")
    if self.obs_clip is not None and not self.obs_clip > 0:
      raise ValueError(f"obs_clip must be None or > 0, got {self.obs_clip}")
    if not self.policy_out_scale > 0:
      raise ValueError(f"policy_out_scale must be > 0, got {self.policy_out_scale}")
    networks.check_std_mode(self.policy_std, "policy_std")
    networks.check_min_std(self.policy_min_std, "policy_min_std")
    networks.check_init_std(self.policy_init_std, self.policy_min_std, "policy_init_std")
    networks.check_squash(self.action_squash)
    for name in ("num_envs", "unroll_length", "num_unrolls", "num_minibatches",
                 "num_epochs"):
      if getattr(self, name) < 1:
        raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")


@struct.dataclass
class PPOHParams:
  """Scalars users sweep: traced, so ``jax.vmap`` runs a grid of them in one program."""

  learning_rate: Any = 3e-4
  entropy_cost: Any = 1e-2
  clip_eps: Any = 0.3
  discount: Any = 0.97
  gae_lambda: Any = 0.95
  value_cost: Any = 0.5
  reward_scale: Any = 1.0
  max_grad_norm: Any = float("inf")  # off by default, as in brax's PPO
  # Iterations at the start whose updates leave the policy as it is (the value network
  # alone learns): a warm-started policy waits for a critic fitted to it. 0: off.
  policy_delay: Any = 0.0

  def as_arrays(self) -> "PPOHParams":
    return PPOHParams(*(jnp.asarray(v, jnp.float32) for v in dataclasses.astuple(self)))


class Transition(NamedTuple):
  """One environment step, batched as [..., B]."""

  obs: jnp.ndarray          # float32 [..., obs_size], raw (unnormalised)
  raw_action: jnp.ndarray   # float32 [..., act_size], the Gaussian sample
  action: jnp.ndarray       # float32 [..., act_size], squashed: what the env executed
  log_prob: jnp.ndarray     # float32 [...], of raw_action under the acting policy
  reward: jnp.ndarray       # float32 [...], the environment's reward
  next_obs: jnp.ndarray     # float32 [..., obs_size], before any automatic reset
  termination: jnp.ndarray  # float32 [...], 1 where the episode ended by failure
  truncation: jnp.ndarray   # float32 [...], 1 where it ended by the time limit
  # float32 [...], 1 where the step was not finite (envs.nonfinite): its reward and next_obs
  # are placeholders, masked out of the losses and statistics; None: every step is finite
  nonfinite: jnp.ndarray | None = None


@struct.dataclass
class TrainState:
  """Everything a PPO iteration reads and writes, except the random key."""

  params: Any               # {"policy": ..., "value": ...}
  opt_state: Any
  obs_stats: RunningStats
  env_state: Any            # batched brax State
  env_steps: jnp.ndarray    # float32 [], environment steps taken so far
  iteration: jnp.ndarray    # int32 []
