"""How a run's ``Settings`` become an algorithm: the ``Algorithm`` (init, step, policy,
traced hyper-parameters) the runner vmaps over runs, for gail, cgail, airl, bc or dagger.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax

from cgail_jax import envs, evaluation, recipes
from cgail_jax import generator_control as gc
from cgail_jax.adversarial import Adversarial
from cgail_jax.baselines import (BC, BCConfig, BCHParams, DAgger, DAggerConfig,
                                 DAggerHParams, warm_start)
from cgail_jax.data import demos, experts
from cgail_jax.host.settings import Settings
from cgail_jax.ppo import PPO
from cgail_jax.step import TrainStep, iterations_per_chunk


@dataclasses.dataclass(frozen=True)
class Algorithm:
  init: Callable[[Any, demos.ExpertData], Any]
  step: TrainStep          # (hparams, state, key, expert) -> (state, metrics)
  policy_fn: Callable[[Any], evaluation.PolicyFn]
  hparams: Callable[..., Any]  # (k, alpha=0.0) -> traced hyper-parameters
  steps_per_step: int      # env steps (bc: gradient steps) one step takes
  default_total: int
  num_envs: int            # environments each run steps (bc: 0)


def build(s: Settings, raw_env, expert_data: demos.ExpertData) -> Algorithm:
  """The algorithm of ``s``, training on ``raw_env`` (unbatched; ``envs.make``)."""
  flags, recipe, bc_recipe = s.flags, s.imitation, s.bc
  ppo_cfg = recipe.ppo
  smoke = flags.preset == "smoke"
  # brax computes observation_size by an eager reset (tens of seconds on a CPU): use the spec.
  obs_size, act_size = s.spec.observation_size, raw_env.action_size
  train_env = lambda: envs.wrap_for_training(raw_env, s.spec.episode_length)
  bc = BC.create(BCConfig.from_ppo(s.bc_policy, batch_size=bc_recipe.batch_size), act_size)
  bc_hp = BCHParams(learning_rate=bc_recipe.learning_rate,
                    entropy_weight=bc_recipe.entropy_weight, l2_weight=bc_recipe.l2_weight)

  if s.adversarial:
    ppo = PPO.create(ppo_cfg, train_env(), act_size)
    control = None
    if s.generator_control:
      control = gc.GeneratorControlConfig(fit_steps=s.density_steps,
                                          batch_size=bc_recipe.batch_size,
                                          learning_rate=bc_recipe.learning_rate,
                                          seed=flags.seed)
    adv = Adversarial.create(ppo, dataclasses.replace(
        recipe.adversarial, algo="airl" if flags.algo == "airl" else "gail",
        generator_control=control, normalize_reward=s.normalize_reward), expert_data)

    def init(key, expert):
      k_adv, k_bc, k_fit = jax.random.split(key, 3)
      state = adv.init(k_adv, obs_size, act_size)
      if recipe.init_from_bc:
        bc_state, _ = bc.train_steps(bc_hp.as_arrays(), bc.init(k_bc, expert), k_fit,
                                     expert, recipe.init_from_bc)
        state = state.replace(ppo=warm_start(state.ppo, bc_state))
      return state

    return Algorithm(
        init=init, step=adv.train_step,
        policy_fn=lambda st: evaluation.gaussian_policy_fn(
            ppo.actor_critic, st.ppo.params["policy"], st.ppo.obs_stats,
            obs_clip=ppo.config.obs_clip),
        hparams=lambda k, alpha=0.0: recipe.hparams.replace(k=k, alpha=alpha),
        steps_per_step=ppo_cfg.steps_per_iteration,
        default_total=(2 * ppo_cfg.steps_per_iteration if smoke else recipe.total_steps),
        num_envs=ppo_cfg.num_envs)

  if flags.algo == "bc":
    return Algorithm(
        init=bc.init, step=bc.train_step, policy_fn=bc.policy_fn,
        hparams=lambda k, alpha=0.0: bc_hp, steps_per_step=1,
        default_total=recipes.SMOKE_BC_STEPS if smoke else bc_recipe.steps, num_envs=0)

  expert = experts.load(flags.env)
  dr = s.dagger
  num_envs = min(ppo_cfg.num_envs, dr.num_envs)
  rows = num_envs * dr.rollout_length
  # every round the run will take (the runner's count: whole rounds in each chunk), so the
  # ring buffer never overwrites the demonstrations
  total = flags.total_steps or dr.rounds * rows
  rounds = flags.chunks * iterations_per_chunk(total, rows, flags.chunks)
  dagger_cfg = DAggerConfig(
      num_envs=num_envs, rollout_length=dr.rollout_length,
      bc_steps_per_round=dr.bc_steps_per_round,
      capacity=expert_data.num_transitions + rounds * rows, bc=bc.config)
  dagger = DAgger.create(dagger_cfg, train_env(), act_size, expert.mean_action)
  return Algorithm(
      init=dagger.init, step=lambda h, st, k, _: dagger.round_step(h, st, k),
      policy_fn=dagger.policy_fn, hparams=lambda k, alpha=0.0: DAggerHParams(bc_hp),
      steps_per_step=dagger_cfg.rows_per_round,
      default_total=dr.rounds * dagger_cfg.rows_per_round,
      num_envs=dagger_cfg.num_envs)


def check_demos(task: str, spec: envs.TaskSpec, path) -> None:
  """A task not built in has no shipped demos: a missing file's line says how to make them."""
  where = demos.demo_path(task, path)
  if not spec.builtin and not where.is_file():
    raise demos.DemoError(
        f"{where}: no such demo file; make them: experiments/train_expert.py --env {task} "
        f"--save-expert DIR, then experiments/make_demos.py --env {task} --expert-dir DIR")
