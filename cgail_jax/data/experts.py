"""Expert policies: saving and loading a trained expert (its PPO recipes: ``recipes.EXPERT``).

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
from cgail_jax.ppo import PPOConfig

REPO_ROOT = Path(__file__).resolve().parents[2]
EXPERT_JSON = "expert.json"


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
  """``data/experts/<envs.file_name(task)>`` (a built-in task's own name)."""
  return REPO_ROOT / "data" / "experts" / envs.file_name(task)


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
  """Loads the expert for ``task`` (default ``default_dir(task)``)."""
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
