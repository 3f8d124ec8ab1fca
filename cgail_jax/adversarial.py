"""GAIL, controlled GAIL and AIRL as one training step: one XLA program per iteration.

One ``train_step``: a rollout of the batched MJX envs with the current policy (PPO's
``collect``); ``disc_updates`` discriminator minibatch steps, each on a fresh expert batch
drawn on device and a policy minibatch drawn from the rollout; rewards for the whole
rollout from the updated discriminator; then PPO's ``learn`` on those rewards. The three
algorithms differ only in the discriminator (``Discriminator.algo``) and in k (traced,
so a vmapped sweep over k and seeds is one program; k = 0 is plain GAIL/AIRL).

With ``AdversarialConfig.generator_control`` set, PPO's loss also carries the generator's
controller u2 (``generator_control``), with a traced gain alpha (alpha = 0: off, exactly).

The recipe ingredients (``AdversarialConfig``, ``AdversarialHParams``): the
discriminator's input normalisation (the demos' fixed statistics, or running statistics of
observations and actions over both batches), a replay of past policy samples, a gradient
penalty (traced coefficient), the reward's form and its running normalisation.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import optax
from flax import struct

from cgail_jax import networks, replay as replay_lib
from cgail_jax.data import demos
from cgail_jax.envs import nonfinite
from cgail_jax import generator_control as gc
from cgail_jax.discriminator import (INPUT_KINDS, REWARDS, Batch, Discriminator,
                                     controlled_loss, gradient_penalty)
from cgail_jax.normalization import RunningStats, kept_rows, masked_mean, masked_std
from cgail_jax.ppo import PPO, PPOHParams, TrainState, Transition, episode_metrics


INPUT_NORMS = ("expert", "running")


@dataclasses.dataclass(frozen=True)
class AdversarialConfig:
  """Static sizes and switches of the discriminator side."""

  algo: str = "gail"                 # "gail" (GAIL and controlled GAIL) or "airl"
  disc_hidden: Sequence[int] = (256, 256)
  disc_updates: int = 8              # minibatch steps per iteration
  disc_batch_size: int = 512         # expert samples per step; as many policy samples
  generator_control: gc.GeneratorControlConfig | None = None  # u2; None: off, as before
  # PPO trains on (r - mean) / std of the learned reward, running statistics over every
  # rollout so far (imitation's RunningNorm). A centred reward is signed: on a terminating
  # task a negative one pays for falling, so it goes with fixed-horizon episodes.
  normalize_reward: bool = False
  disc_input_norm: str = "expert"
  """How the inputs are normalised. "expert": observations by the demos' fixed statistics,
  actions raw; "running": observations and actions by running statistics of every batch
  the discriminator saw, expert and policy (imitation's RunningNorm)."""
  replay_size: int = 0
  """Past policy samples the discriminator's policy batches are drawn from (a ring buffer
  filled with up to this many samples of each rollout); 0: this rollout's only."""
  gradient_penalty: bool = False
  """Build the gradient penalty; its weight ``AdversarialHParams.grad_penalty`` is traced
  (0 turns it off for a run of the grid)."""
  reward: str = "positive"
  """GAIL's generator reward: ``discriminator.REWARDS``."""
  disc_input: str = "state_action"
  """What the discriminator sees: "state_action" (s, a) or "state" (s only, JaxIRL's):
  ``discriminator.INPUT_KINDS``."""

  def validate(self) -> None:
    if self.disc_input_norm not in INPUT_NORMS:
      raise ValueError(f"disc_input_norm must be one of {', '.join(INPUT_NORMS)}, "
                       f"got {self.disc_input_norm!r}")
    if self.reward not in REWARDS:
      raise ValueError(f"reward must be one of {', '.join(REWARDS)}, got {self.reward!r}")
    if self.disc_input not in INPUT_KINDS:
      raise ValueError(f"disc_input must be one of {', '.join(INPUT_KINDS)}, "
                       f"got {self.disc_input!r}")
    if self.replay_size < 0:
      raise ValueError(f"replay_size must be >= 0, got {self.replay_size}")


@struct.dataclass
class AdversarialHParams:
  """Traced scalars: vmap over any of them (k above all) runs one program."""

  ppo: PPOHParams = PPOHParams()
  k: Any = 0.0                       # the controller's gain (eq. 31); 0 = no controller
  disc_learning_rate: Any = 3e-4
  alpha: Any = 0.0                   # u2's gain (eq. 19); 0 = off. Needs generator_control
  grad_penalty: Any = 0.0            # weight of the gradient penalty (needs the switch)
  grad_penalty_target: Any = 0.0     # its target norm: 0 zero-centred, 1 WGAN-GP

  def as_arrays(self) -> "AdversarialHParams":
    f32 = lambda v: jnp.asarray(v, jnp.float32)
    scalars = {f.name: f32(getattr(self, f.name)) for f in dataclasses.fields(self)
               if f.name != "ppo"}
    return AdversarialHParams(ppo=self.ppo.as_arrays(), **scalars)


@struct.dataclass
class AdversarialState:
  ppo: TrainState
  disc_params: Any
  disc_opt_state: Any
  reward_stats: RunningStats          # of the learned reward (used if normalize_reward)
  obs_stats: RunningStats             # the discriminator's input statistics ("running")
  act_stats: RunningStats
  replay: Any                         # replay.Replay, or None without one


def finite_steps(flat: Transition) -> Transition:
  """A flat rollout (leaves [N, ...]) whose non-finite steps' rows read as finite steps'
  (``normalization.kept_rows``): what the discriminator's batches, statistics and replay
  and the learned reward see, so that none holds a step's placeholders. Every step finite:
  the same values."""
  finite = nonfinite.finite_mask(flat)
  if finite is None:
    return flat
  rows = kept_rows(finite)
  return jax.tree.map(lambda x: x[rows], flat)


@dataclasses.dataclass(frozen=True)
class Adversarial:
  """Static parts of an adversarial imitation learner."""

  ppo: PPO
  disc: Discriminator
  config: AdversarialConfig
  expert_obs_stats: RunningStats     # fixed input normaliser of the discriminator
  expert_density: gc.ExpertDensity | None = None  # E of u2, fitted once in ``create``

  @classmethod
  def create(cls, ppo: PPO, config: AdversarialConfig, expert: demos.ExpertData):
    config.validate()
    stats = RunningStats.create(expert.obs.shape[-1]).update(expert.obs)
    density = None
    if config.generator_control is not None:
      density = gc.fit_for_policy(config.generator_control, expert, ppo.actor_critic.policy,
                                  ppo.config.normalize_observations)
    return cls(ppo, Discriminator(config.algo, tuple(config.disc_hidden),
                                      input_kind=config.disc_input), config, stats,
               density)

  @property
  def disc_optimizer(self):
    return optax.scale_by_adam()

  def init(self, key, observation_size: int, action_size: int) -> AdversarialState:
    k_ppo, k_disc = jax.random.split(key)
    params = self.disc.init(k_disc, observation_size, action_size)
    replay = (replay_lib.Replay.create(self.config.replay_size, observation_size, action_size)
              if self.config.replay_size else None)
    return AdversarialState(self.ppo.init(k_ppo, observation_size), params,
                            self.disc_optimizer.init(params), RunningStats.create(1),
                            RunningStats.create(observation_size),
                            RunningStats.create(action_size), replay)

  def input_stats(self, state: AdversarialState):
    """(obs_stats, act_stats) the discriminator normalises its inputs with."""
    if self.config.disc_input_norm == "running":
      return state.obs_stats, state.act_stats
    return self.expert_obs_stats, None

  def _log_pi(self, ppo_state: TrainState, obs, action):
    """log pi(action | obs) of env actions [N, act] (rollout or expert), float32 [N]: the
    same env-space density for both batches (``networks.env_log_prob``)."""
    policy = self.ppo.actor_critic.policy
    obs = ppo_state.obs_stats.normalize(obs, self.ppo.config.obs_clip)  # as PPO's rollout
    mean, log_std = policy.apply(ppo_state.params["policy"], obs)
    return networks.env_log_prob(mean, log_std, action, policy.action_squash)

  def _batch(self, ppo_state, obs, action, next_obs, terminal) -> Batch:
    log_pi = (self._log_pi(ppo_state, obs, action) if self.disc.algo == "airl"
              else jnp.zeros(obs.shape[:-1]))
    return Batch(obs, action, next_obs, terminal, log_pi)

  def disc_step(self, hparams, state: AdversarialState, flat: Transition,
                expert: demos.ExpertData, key):
    """``disc_updates`` optimiser steps; returns (state, mean metrics)."""
    cfg = self.config
    discount = hparams.ppo.discount
    flat = finite_steps(flat)
    source = flat  # where policy batches come from: this rollout, or the replay
    if cfg.replay_size:
      key, k_insert = jax.random.split(key)
      buffer = state.replay.insert(flat.obs, flat.action, flat.next_obs, flat.termination,
                                   k_insert)
      state = state.replace(replay=buffer)
      source = Transition(obs=buffer.obs, action=buffer.action, next_obs=buffer.next_obs,
                          termination=buffer.terminal, raw_action=None, log_prob=None,
                          reward=None, truncation=None)
      draw = lambda k: buffer.sample_indices(k, cfg.disc_batch_size)
    else:
      n = flat.obs.shape[0]
      draw = lambda k: jax.random.randint(k, (cfg.disc_batch_size,), 0, n)
    running = cfg.disc_input_norm == "running"

    def update(carry, step_key):
      params, opt_state, obs_stats, act_stats = carry
      k_pol, k_exp = jax.random.split(step_key)
      idx = draw(k_pol)
      pol = self._batch(state.ppo, source.obs[idx], source.action[idx], source.next_obs[idx],
                        source.termination[idx])
      e = demos.sample(expert, k_exp, cfg.disc_batch_size)
      exp = self._batch(state.ppo, e.obs, e.action, e.next_obs, e.done)
      if running:
        obs_stats = obs_stats.update(jnp.concatenate([exp.obs, pol.obs]))
        act_stats = act_stats.update(jnp.concatenate([exp.action, pol.action]))
        norm = (obs_stats, act_stats)
      else:
        norm = (self.expert_obs_stats, None)

      def loss_fn(p):
        logit = lambda b: self.disc.logits(p, norm[0], b, discount, norm[1])
        loss, metrics = controlled_loss(logit(exp), logit(pol), hparams.k)
        if cfg.gradient_penalty:
          norms = self.disc.input_grad_norms(p, norm[0], exp, pol, discount,
                                             jax.random.fold_in(step_key, 1), norm[1])
          penalty = gradient_penalty(norms, hparams.grad_penalty_target)
          loss = loss + hparams.grad_penalty * penalty
          metrics = dict(metrics, **{"disc/grad_penalty": penalty,
                                     "disc/input_grad_norm": jnp.mean(norms)})
        return loss, metrics

      grads, metrics = jax.grad(loss_fn, has_aux=True)(params)
      updates, opt_state = self.disc_optimizer.update(grads, opt_state, params)
      params = jax.tree.map(lambda p, u: p - hparams.disc_learning_rate * u, params, updates)
      return (params, opt_state, obs_stats, act_stats), metrics

    carry = (state.disc_params, state.disc_opt_state, state.obs_stats, state.act_stats)
    (params, opt_state, obs_stats, act_stats), metrics = jax.lax.scan(
        update, carry, jax.random.split(key, cfg.disc_updates))
    state = state.replace(disc_params=params, disc_opt_state=opt_state, obs_stats=obs_stats,
                          act_stats=act_stats)
    return state, jax.tree.map(jnp.mean, metrics)

  def rewards(self, hparams, state: AdversarialState, traj: Transition):
    """The learned reward for every rollout step, float32 [U, T, B]; a non-finite step's is a
    finite step's (``finite_steps``): GAE leaves it out, and the reward's statistics see
    only finite steps (one of them twice)."""
    shape = traj.reward.shape
    flat = finite_steps(jax.tree.map(lambda x: x.reshape((-1,) + x.shape[len(shape):]), traj))
    batch = self._batch(state.ppo, flat.obs, flat.action, flat.next_obs, flat.termination)
    obs_stats, act_stats = self.input_stats(state)
    r = self.disc.reward(state.disc_params, obs_stats, batch, hparams.ppo.discount,
                         act_stats, self.config.reward)
    return r.reshape(shape)

  def _generator_control(self, hparams: AdversarialHParams, traj: Transition) -> dict:
    """``learn``'s u2 arguments: the bound loss term and log E of the rollout [U, T, B]."""
    if self.expert_density is None:
      return {}
    term = gc.policy_term(hparams.alpha, hparams.ppo.entropy_cost,
                          self.config.generator_control.max_log_ratio, hparams.ppo.clip_eps)
    # clip: pi's density is that of the unclipped sample, so E's must be too; tanh:
    # ppo_loss hands the term env-space densities, so E's is of the same env action
    return {"policy_term": term,
            "term_data": self.expert_density.log_prob_of_sample(traj.obs, traj.raw_action)}

  def train_step(self, hparams: AdversarialHParams, state: AdversarialState, key,
                 expert: demos.ExpertData):
    """One iteration: rollout, discriminator updates, learned rewards, PPO update."""
    k_collect, k_disc, k_learn = jax.random.split(key, 3)
    ppo_state, traj, stats = self.ppo.collect(state.ppo, k_collect)
    state = state.replace(ppo=ppo_state)
    flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[3:]), traj)
    state, disc_metrics = self.disc_step(hparams, state, flat, expert, k_disc)
    rewards = raw = self.rewards(hparams, state, traj)
    if self.config.normalize_reward:
      reward_stats = state.reward_stats.update(raw.reshape(-1, 1))
      state = state.replace(reward_stats=reward_stats)
      rewards = reward_stats.normalize(raw[..., None])[..., 0]
    ppo_state, ppo_metrics = self.ppo.learn(hparams.ppo, state.ppo, traj, rewards, k_learn,
                                            **self._generator_control(hparams, traj))
    finite = nonfinite.finite_mask(traj)
    metrics = {**ppo_metrics, **disc_metrics, **episode_metrics(stats, traj),
               "disc/reward_mean": masked_mean(raw, finite),
               "disc/reward_std": masked_std(raw, finite)}
    return state.replace(ppo=ppo_state), metrics
