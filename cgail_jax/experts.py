"""Expert policies: per-task PPO defaults, and saving/loading a trained expert.

An expert directory (``data/experts/<task>/``) holds ``policy/`` (orbax: the Gaussian
policy's parameters and the observation normaliser) and ``expert.json`` (the network
shape and action squash, solver settings, training steps and evaluation return), which
is all DAgger, the demonstrations and the benchmarks need to query the expert later. An
expert.json without ``action_squash`` (those shipped before it existed) is a clip policy.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp

from cgail_jax import checkpoint, envs, evaluation, networks
from cgail_jax.envs import solver as solver_lib
from cgail_jax.normalization import OBS_CLIP, RunningStats
from cgail_jax.ppo import PPOConfig, PPOHParams

REPO_ROOT = Path(__file__).resolve().parent.parent
EXPERT_JSON = "expert.json"


@dataclasses.dataclass(frozen=True)
class ExpertRecipe:
  """How an expert for one task is trained: PPO sizes, PPO scalars, a step budget."""

  config: PPOConfig
  hparams: PPOHParams
  total_steps: int


# Ant: brax's published MJX Ant PPO settings (4096 envs, unroll 5, batch 2048 x 32
# minibatches, 4 updates, discount 0.97, reward scaling 10, entropy 1e-2). The others
# use longer unrolls and a smaller entropy bonus, as brax's HalfCheetah/Hopper settings do.
# The MJX tasks' policy: std as a softplus head (brax's) and advantages recomputed before
# every epoch. With the state-independent std and once-per-iteration advantages, Ant's
# return collapsed early (CPU, 256 envs: 685 -> 76 by 0.6M steps, 465 at 2M; this setting
# 1129 at 2M, never below 638; benchmarks/results/ppo_variants_ant-2026-12-14-cpu.md), and
# on one H200 at 4096 envs it reached 1259 at 31M steps against brax's 3325. This setting on
# one H100 (expert_training_ant_swimmer-2026-12-14-NVIDIA_H100_80GB_HBM3.md): Ant 1355 at 21M
# (old: 449, brax: 2234 at 18.7M), still climbing.
# Per-minibatch advantages (brax's; `train_expert.py --advantages minibatch`) did better
# on Ant at 4096 envs on one H100 (1677 at 21.3M steps against 950 per epoch, brax 2719;
# ppo_throughput_ant-2026-12-14-NVIDIA_H100_80GB_HBM3.md) and at 1024 on the CPU (worst
# point of two seeds 195, 192 against 56, 65; ppo_throughput_ant-2026-12-14-cpu-10.md), but
# at 256 envs, Table 1's setting, both seeds ended lower (800, 1244 against 1111, 1454; -11
# to -13, within Ant's chunk-to-chunk evaluation noise), so the recipes keep per-epoch.
_POLICY = dict(policy_std="softplus", advantages_per_epoch=True)
_LOCOMOTION = PPOConfig(num_envs=4096, unroll_length=20, num_unrolls=4,
                        num_minibatches=32, num_epochs=8, **_POLICY)
RECIPES: dict[str, ExpertRecipe] = {
    "pointmass": ExpertRecipe(
        PPOConfig(num_envs=64, unroll_length=10, num_unrolls=2, num_minibatches=4,
                  num_epochs=4, policy_hidden=(32, 32), value_hidden=(64, 64)),
        PPOHParams(learning_rate=1e-3, entropy_cost=1e-3, discount=0.95), 200_000),
    "ant": ExpertRecipe(
        PPOConfig(num_envs=4096, unroll_length=5, num_unrolls=16, num_minibatches=32,
                  num_epochs=4, **_POLICY),
        PPOHParams(learning_rate=3e-4, entropy_cost=1e-2, discount=0.97, reward_scale=10.0),
        50_000_000),
    "halfcheetah": ExpertRecipe(
        _LOCOMOTION,
        PPOHParams(learning_rate=3e-4, entropy_cost=1e-3, discount=0.95, reward_scale=1.0),
        50_000_000),
    "hopper": ExpertRecipe(
        _LOCOMOTION,
        PPOHParams(learning_rate=3e-4, entropy_cost=1e-3, discount=0.99, reward_scale=1.0),
        30_000_000),
    # Swimmer: discount 0.9999, as rl-baselines3-zoo's PPO Swimmer setting. At 0.995 PPO sat
    # at 35-50 for 13M steps (one H100, 2026-12-14); at 0.9999 a 256-env CPU run evaluated
    # at 284 after 0.5M steps (the paper's expert: 298).
    "swimmer": ExpertRecipe(
        _LOCOMOTION,
        PPOHParams(learning_rate=3e-4, entropy_cost=1e-3, discount=0.9999, reward_scale=10.0),
        30_000_000),
    "walker2d": ExpertRecipe(
        _LOCOMOTION,
        PPOHParams(learning_rate=3e-4, entropy_cost=1e-3, discount=0.99, reward_scale=1.0),
        30_000_000),
}


# brax's PPO choices where ours has others (each a PPOConfig field; the task's sizes and
# scalars are kept): tanh-squashed actions, advantages for every minibatch by brax's
# lookahead estimator, time-limit steps masked from the value loss, Adam eps 1e-8 and a
# LeCun-uniform policy output layer, on the softplus std head. On MJX Ant at 4096 envs on
# one H100 it evaluated 779 / 857 / 1369 / 2248 / 2684 at 4.3M ... 21.3M steps against
# brax's PPO's 447 / 584 / 1117 / 2048 / 2761 in the same run, at 1.93x its steps/s
# (benchmarks/results/ppo_throughput_ant-2026-12-15-NVIDIA_H100_80GB_HBM3.md; one seed each).
# `train_expert.py --ppo brax`; the recipes above stay as the shipped experts were trained.
BRAX_PPO = dict(policy_std="softplus", action_squash="tanh", advantages_per_epoch=False,
                advantages_per_minibatch=True, advantage_estimator="lookahead",
                truncation="mask", adam_eps=1e-8, policy_out_scale=1.0)
PPO_PRESETS = ("recipe", "brax")


def ppo_config(task: str, preset: str = "recipe") -> PPOConfig:
  """The task's recipe PPOConfig; with preset "brax", BRAX_PPO's fields over it. Raises
  ValueError for another preset."""
  if preset not in PPO_PRESETS:
    raise ValueError(f"--ppo must be one of {', '.join(PPO_PRESETS)}, got {preset!r}")
  config = RECIPES[task].config
  return dataclasses.replace(config, **BRAX_PPO) if preset == "brax" else config


def recorded_solver_settings(info: dict) -> "str | solver_lib.SolverSettings":
  """The MJX solver settings an expert trained under (expert.json's ``solver_settings``),
  for ``envs.make``; "tuned" where expert.json has none (written before they were recorded)."""
  recorded = info.get("solver_settings")
  return solver_lib.SolverSettings(**recorded) if recorded else "tuned"


@dataclasses.dataclass(frozen=True)
class Expert:
  """A trained policy that can be queried on device."""

  task: str
  actor_critic: networks.ActorCritic
  policy_params: Any
  obs_stats: RunningStats
  info: dict

  @property
  def obs_clip(self) -> float | None:
    """The normalised observations' clip it trained with (``PPOConfig.obs_clip``; absent
    from expert.json: written before it was an option, when every expert clipped at 10)."""
    return self.info.get("obs_clip", OBS_CLIP)

  @property
  def solver_settings(self) -> "str | solver_lib.SolverSettings":
    return recorded_solver_settings(self.info)

  def policy_fn(self, deterministic: bool = True) -> evaluation.PolicyFn:
    return evaluation.gaussian_policy_fn(self.actor_critic, self.policy_params,
                                         self.obs_stats, deterministic, self.obs_clip)

  def mean_action(self, obs):
    """The expert's action (its mean, squashed) for raw observations float32 [..., obs]."""
    policy = self.actor_critic.policy
    mean, _ = policy.apply(self.policy_params, self.obs_stats.normalize(obs, self.obs_clip))
    return networks.env_action(mean, policy.action_squash)


def default_dir(task: str) -> Path:
  return REPO_ROOT / "data" / "experts" / task


def save(directory, task: str, config: PPOConfig, policy_params, obs_stats: RunningStats,
         info: dict) -> None:
  """Writes an expert directory (replacing ``policy/`` and ``expert.json``)."""
  directory = Path(directory)
  directory.mkdir(parents=True, exist_ok=True)
  checkpoint.save_pytree(directory / "policy",
                         {"policy": policy_params, "obs_stats": obs_stats})
  meta = dict(info, task=task, policy_hidden=list(config.policy_hidden),
              activation=config.activation, policy_std=config.policy_std,
              policy_min_std=config.policy_min_std, policy_init_std=config.policy_init_std,
              action_squash=config.action_squash, obs_clip=config.obs_clip,
              observation_size=int(obs_stats.mean.shape[0]))
  checkpoint.write_json(directory / EXPERT_JSON, meta)


def load(task: str, directory=None) -> Expert:
  """Loads the expert for ``task`` (default ``data/experts/<task>/``)."""
  spec = envs.task_spec(task)
  directory = Path(directory) if directory is not None else default_dir(task)
  meta = checkpoint.read_json(directory / EXPERT_JSON)
  if meta.get("task") != task:
    raise checkpoint.CheckpointError(
        f"{directory / EXPERT_JSON}: expert is for task {meta.get('task')!r}, not {task!r}")
  squash = meta.get("action_squash", "clip")  # absent: written before tanh existed
  if squash not in networks.SQUASHES:
    raise checkpoint.CheckpointError(f"{directory / EXPERT_JSON}: action_squash {squash!r} "
                                     f"is not one of {networks.SQUASHES}")
  # absent: written before the floor was an option, when every expert had the default
  min_std = meta.get("policy_min_std", networks.MIN_STD)
  init_std = meta.get("policy_init_std")  # absent or None: the start moved with the floor
  try:
    networks.check_min_std(min_std, "policy_min_std")
    networks.check_init_std(init_std, min_std, "policy_init_std")
  except ValueError as e:
    raise checkpoint.CheckpointError(f"{directory / EXPERT_JSON}: {e}") from None
  obs_clip = meta.get("obs_clip", OBS_CLIP)
  if obs_clip is not None and not (isinstance(obs_clip, (int, float)) and obs_clip > 0):
    raise checkpoint.CheckpointError(f"{directory / EXPERT_JSON}: obs_clip must be null or "
                                     f"a number > 0, got {obs_clip!r}")
  ac = networks.make_actor_critic(spec.action_size, meta["policy_hidden"],
                                  activation=meta["activation"],
                                  std_mode=meta.get("policy_std", "vector"),
                                  action_squash=squash,
                                  min_std=float(min_std),
                                  init_std=None if init_std is None else float(init_std))
  template = {
      "policy": ac.policy.init(jax.random.PRNGKey(0), jnp.zeros((1, spec.observation_size))),
      "obs_stats": RunningStats.create(spec.observation_size),
  }
  tree = checkpoint.restore_pytree(directory / "policy", template)
  return Expert(task, ac, tree["policy"], tree["obs_stats"], meta)
