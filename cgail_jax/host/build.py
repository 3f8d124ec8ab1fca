"""How a ``RunConfig`` becomes an algorithm: the task's recipe under the flags, and the
``Algorithm`` (init, step, policy, traced hyper-parameters) the runner vmaps over runs.

config.json's ``args`` and ``recipe`` are written (and read back on resume) here too.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any, Callable

import jax

from cgail_jax import envs, evaluation, networks, provenance, recipes
from cgail_jax import generator_control as gc
from cgail_jax.adversarial import Adversarial
from cgail_jax.baselines import (BC, BCConfig, BCHParams, DAgger, DAggerConfig,
                                 DAggerHParams, warm_start)
from cgail_jax.data import demos, experts
from cgail_jax.host import loop
from cgail_jax.host.config import RunConfig
from cgail_jax.ppo import PPO, PPOConfig


@dataclasses.dataclass(frozen=True)
class Algorithm:
  init: Callable[[Any, demos.ExpertData], Any]
  step: Callable[[Any, Any, Any, demos.ExpertData], tuple[Any, dict]]
  policy_fn: Callable[[Any], evaluation.PolicyFn]
  hparams: Callable[..., Any]  # (k, alpha=0.0) -> traced hyper-parameters
  steps_per_step: int      # env steps (bc: gradient steps) one step takes
  default_total: int
  num_envs: int            # environments each run steps (bc: 0)


def imitation_recipe(cfg: RunConfig) -> recipes.ImitationRecipe:
  """The task's recipe of kind ``--recipe`` (``recipes.imitation``) with the other flags (and
  ``--preset smoke``) over it."""
  recipe = cfg.imitation_recipe()
  ppo_cfg, adv_cfg = recipe.ppo, recipe.adversarial
  if cfg.preset == "smoke":
    ppo_cfg = dataclasses.replace(ppo_cfg, **recipes.SMOKE_PPO)
    adv_cfg = dataclasses.replace(adv_cfg, **recipes.SMOKE_DISC)
    if recipe.init_from_bc:
      recipe = dataclasses.replace(recipe, init_from_bc=recipes.SMOKE_BC_STEPS)
  if cfg.num_envs is not None:
    ppo_cfg = dataclasses.replace(ppo_cfg, num_envs=cfg.num_envs)
  if cfg.policy_min_std is not None:
    ppo_cfg = dataclasses.replace(ppo_cfg, policy_min_std=cfg.policy_min_std)
  staggered = (cfg.staggered_starts if cfg.staggered_starts is not None
               else envs.task_spec(cfg.env).staggered_starts)
  if staggered != ppo_cfg.staggered_starts:
    ppo_cfg = dataclasses.replace(ppo_cfg, staggered_starts=staggered)
  if cfg.policy_init_std is not None:  # above the recipe's floor too, not only the flag's
    networks.check_init_std(cfg.policy_init_std, ppo_cfg.policy_min_std, "--policy-init-std")
    ppo_cfg = dataclasses.replace(ppo_cfg, policy_init_std=cfg.policy_init_std)
  disc = {k: getattr(cfg, k) for k in ("disc_updates", "disc_batch_size")
          if getattr(cfg, k) is not None}
  adv_cfg = dataclasses.replace(adv_cfg, **disc)
  ppo_flags = {k: getattr(cfg, k) for k in ("learning_rate", "entropy_cost", "policy_delay")
               if getattr(cfg, k) is not None}
  hparams = recipe.hparams.replace(ppo=dataclasses.replace(recipe.hparams.ppo, **ppo_flags))
  if cfg.disc_learning_rate is not None:
    hparams = hparams.replace(disc_learning_rate=cfg.disc_learning_rate)
  flags = {k: getattr(cfg, k) for k in ("init_from_bc", "matmul_precision")
           if getattr(cfg, k) is not None}
  return dataclasses.replace(recipe, ppo=ppo_cfg, hparams=hparams, adversarial=adv_cfg,
                             **flags)


def matmul_precision(precision: str | None):
  """A context in which JAX traces with this matmul precision (None: JAX's own setting)."""
  return contextlib.nullcontext() if precision is None else jax.default_matmul_precision(
      precision)


def ppo_setup(cfg: RunConfig) -> tuple[PPOConfig, Any]:
  """The generator's (PPOConfig, PPOHParams): ``imitation_recipe``'s."""
  recipe = imitation_recipe(cfg)
  return recipe.ppo, recipe.hparams.ppo


def dagger_recipe(cfg: RunConfig) -> recipes.DAggerRecipe:
  recipe = recipes.SMOKE_DAGGER if cfg.preset == "smoke" else recipes.DAGGER
  if cfg.dagger_rounds_steps is not None:
    recipe = dataclasses.replace(recipe, bc_steps_per_round=cfg.dagger_rounds_steps)
  return recipe


def bc_policy(cfg: RunConfig, ppo_cfg: PPOConfig) -> PPOConfig:
  """The policy BC fits: the generator's (a warm start must match it), but BC and DAgger
  on their own keep the expert's std floor unless --policy-min-std says otherwise: the
  imitation recipes' floor is for the adversarial learners' exploration."""
  if cfg.algo in ("bc", "dagger") and cfg.policy_min_std is None:
    expert = recipes.EXPERT[cfg.recipe_task()]
    return dataclasses.replace(ppo_cfg, policy_min_std=expert.config.policy_min_std)
  return ppo_cfg


def build(cfg: RunConfig, raw_env, expert_data: demos.ExpertData,
          recipe: recipes.ImitationRecipe | None = None) -> Algorithm:
  """The algorithm of ``cfg``, training on ``raw_env`` (unbatched; ``envs.make``); gail,
  cgail and airl with ``recipe`` (default: ``imitation_recipe(cfg)``)."""
  recipe = recipe or imitation_recipe(cfg)
  ppo_cfg = recipe.ppo
  smoke = cfg.preset == "smoke"
  # brax computes observation_size by an eager reset (tens of seconds on a CPU): use the spec.
  spec = envs.task_spec(cfg.env)
  obs_size, act_size = spec.observation_size, raw_env.action_size
  bc_recipe = cfg.bc_recipe()
  bc = BC.create(BCConfig.from_ppo(bc_policy(cfg, ppo_cfg), batch_size=bc_recipe.batch_size),
                 act_size)
  bc_hp = BCHParams(learning_rate=bc_recipe.learning_rate,
                    entropy_weight=bc_recipe.entropy_weight, l2_weight=bc_recipe.l2_weight)

  if cfg.algo in ("gail", "cgail", "airl"):
    ppo = PPO.create(ppo_cfg, envs.wrap_for_training(raw_env, spec.episode_length), act_size)
    control = None
    if cfg.generator_control():
      steps = cfg.density_steps or (recipes.SMOKE_DENSITY_STEPS if smoke
                                    else recipes.DENSITY_STEPS)
      control = gc.GeneratorControlConfig(fit_steps=steps, batch_size=bc_recipe.batch_size,
                                          learning_rate=bc_recipe.learning_rate,
                                          seed=cfg.seed)
    adv = Adversarial.create(ppo, dataclasses.replace(
        recipe.adversarial, algo="airl" if cfg.algo == "airl" else "gail",
        generator_control=control, normalize_reward=cfg.train_normalize_reward(recipe)),
        expert_data)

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
        policy_fn=lambda s: evaluation.gaussian_policy_fn(
            ppo.actor_critic, s.ppo.params["policy"], s.ppo.obs_stats,
            obs_clip=ppo.config.obs_clip),
        hparams=lambda k, alpha=0.0: recipe.hparams.replace(k=k, alpha=alpha),
        steps_per_step=ppo_cfg.steps_per_iteration,
        default_total=(2 * ppo_cfg.steps_per_iteration if smoke else recipe.total_steps),
        num_envs=ppo_cfg.num_envs)

  if cfg.algo == "bc":
    return Algorithm(
        init=bc.init, step=bc.train_step, policy_fn=bc.policy_fn,
        hparams=lambda k, alpha=0.0: bc_hp, steps_per_step=1,
        default_total=recipes.SMOKE_BC_STEPS if smoke else bc_recipe.steps, num_envs=0)

  expert = experts.load(cfg.env)
  dr = dagger_recipe(cfg)
  num_envs = min(ppo_cfg.num_envs, dr.num_envs)
  rows = num_envs * dr.rollout_length
  # every round the run will take (the runner's count: whole rounds in each chunk), so the
  # ring buffer never overwrites the demonstrations
  total = cfg.total_steps or dr.rounds * rows
  rounds = cfg.chunks * loop.iterations_per_chunk(total, rows, cfg.chunks)
  dagger_cfg = DAggerConfig(
      num_envs=num_envs, rollout_length=dr.rollout_length,
      bc_steps_per_round=dr.bc_steps_per_round,
      capacity=expert_data.num_transitions + rounds * rows, bc=bc.config)
  dagger = DAgger.create(dagger_cfg, envs.wrap_for_training(raw_env, spec.episode_length),
                         act_size, expert.mean_action)
  return Algorithm(
      init=dagger.init, step=lambda h, s, k, e: dagger.round_step(h, s, k),
      policy_fn=dagger.policy_fn, hparams=lambda k, alpha=0.0: DAggerHParams(bc_hp),
      steps_per_step=dagger_cfg.rows_per_round,
      default_total=dr.rounds * dagger_cfg.rows_per_round,
      num_envs=dagger_cfg.num_envs)


def config_record(cfg: RunConfig) -> dict:
  """config.json's ``args``: the flags, with every recipe default they left open written out
  (the exact settings; a resume reads them back, whatever the recipes say by then)."""
  bc = cfg.bc_recipe()
  recipe = imitation_recipe(cfg)
  cfg = dataclasses.replace(
      cfg, bc_learning_rate=bc.learning_rate, bc_batch_size=bc.batch_size,
      bc_entropy_weight=bc.entropy_weight, bc_l2_weight=bc.l2_weight,
      dagger_rounds_steps=dagger_recipe(cfg).bc_steps_per_round,
      disc_learning_rate=float(recipe.hparams.disc_learning_rate),
      disc_updates=recipe.adversarial.disc_updates,
      disc_batch_size=recipe.adversarial.disc_batch_size, init_from_bc=recipe.init_from_bc,
      policy_delay=int(recipe.hparams.ppo.policy_delay),
      staggered_starts=recipe.ppo.staggered_starts,
      matmul_precision=cfg.run_matmul_precision(recipe))
  return {k: (str(v) if isinstance(v, Path) else v) for k, v in dataclasses.asdict(cfg).items()}


def recipe_record(cfg: RunConfig, recipe: recipes.ImitationRecipe | None = None) -> dict:
  """config.json's ``recipe``: every setting of the adversarial learners' recipe (default:
  ``imitation_recipe(cfg)``)."""
  recipe = recipe or imitation_recipe(cfg)
  return {"ppo": dataclasses.asdict(recipe.ppo),
          "hparams": jax.tree.map(float, dataclasses.asdict(recipe.hparams)),
          "adversarial": dataclasses.asdict(recipe.adversarial),
          "total_steps": recipe.total_steps, "init_from_bc": recipe.init_from_bc,
          "matmul_precision": recipe.matmul_precision,
          "fixed_horizon": cfg.train_fixed_horizon(recipe),
          "normalize_reward": cfg.train_normalize_reward(recipe)}


def conditions_record(cfg: RunConfig) -> dict:
  """What every row of a task shares whatever its algorithm: the task's recipes as the flags
  resolve them (imitation, BC, DAgger), its demos, evaluation episodes and seeds (the keys).
  Its ``provenance.json_hash`` is a run's ``recipe_hash``; the algorithm's own settings
  (algo, k, budget, chunks) are config.json's ``args``."""
  recipe = imitation_recipe(cfg)
  imitation = recipe_record(cfg, recipe)
  del imitation["fixed_horizon"], imitation["normalize_reward"]  # what the algo makes of it
  imitation["fixed_horizon"] = recipe.fixed_horizon
  return {"env": cfg.env, "imitation": imitation,
          "bc": dataclasses.asdict(cfg.bc_recipe()),
          "dagger": dataclasses.asdict(dagger_recipe(cfg)),
          "demos": str(demos.demo_path(cfg.env, cfg.demos)),
          "eval_episodes": cfg.eval_episodes, "seeds": cfg.seeds, "seed": cfg.seed,
          "matmul_precision": cfg.run_matmul_precision(recipe)}  # BC's, DAgger's too


def run_hashes(cfg: RunConfig) -> dict:
  """config.json's and eval.json's ``hashes``: the code, data (``provenance.source_hashes``)
  and ``conditions_record`` a run ran."""
  return {**provenance.source_hashes(),
          "recipe_hash": provenance.json_hash(conditions_record(cfg))}


def recipe_from_record(task: str, override: str | None = None) -> dict:
  """config.json's ``recipe_from`` for a task not built in: the built-in task whose
  recipes it trains with, and why (``envs.recipe_origin``); nothing for a built-in task."""
  if envs.task_spec(task).builtin:
    return {}
  base, why = envs.recipe_origin(task, override)
  return {"recipe_from": {"task": base, "why": why}}


def announce_recipe_from(task: str, override: str | None = None,
                         fixed_horizon: bool = False) -> None:
  """One stderr line saying which built-in task's recipes a task not built in trains with,
  and, where ``fixed_horizon`` (the run trains a task that may terminate at the fixed
  horizon), that its episodes run to the time limit."""
  spec = envs.task_spec(task)
  if not spec.builtin and jax.process_index() == 0:
    base, why = envs.recipe_origin(task, override)
    horizon = ("; it trains at the fixed horizon, every episode to the time limit "
               "(--fixed-horizon False: the terminating task)"
               if fixed_horizon and spec.terminates else "")
    print(f"{task}: not a built-in task; its recipes are {base}'s ({why}){horizon}",
          file=sys.stderr)


def check_num_envs(config: PPOConfig, from_flag: bool) -> None:
  """PPO splits its num_unrolls x num_envs rollouts into equal minibatches: a ValueError
  naming the nearest --num-envs values that do (``PPOConfig.validate`` in PPO's terms)."""
  n, m = config.num_envs, config.num_minibatches
  multiple = m // math.gcd(m, config.num_unrolls)
  if n < 1 or n % multiple == 0:
    return
  below, above = n // multiple * multiple, (n // multiple + 1) * multiple
  nearest = " or ".join(str(v) for v in (below, above) if v >= 1)
  what = f"--num-envs {n}" if from_flag else f"the recipe's num_envs {n}"
  raise ValueError(f"{what} does not split into {m} PPO minibatches of whole rollouts "
                   f"(num_envs must be a multiple of {multiple}): try --num-envs {nearest}")


def check_demos(task: str, spec: envs.TaskSpec, path) -> None:
  """A task not built in has no shipped demos: a missing file's line says how to make them."""
  where = demos.demo_path(task, path)
  if not spec.builtin and not where.is_file():
    raise demos.DemoError(
        f"{where}: no such demo file; make them: experiments/train_expert.py --env {task} "
        f"--save-expert DIR, then experiments/make_demos.py --env {task} --expert-dir DIR")


def from_record(record: dict) -> RunConfig:
  """The RunConfig of a config.json's ``args`` (``config_record``); unknown keys dropped."""
  fields = {f.name: f for f in dataclasses.fields(RunConfig)}
  values = {k: (Path(v) if v is not None and k in ("demos", "out", "resume") else v)
            for k, v in record.items() if k in fields}
  if "recipe" not in record and _made_warm(record):
    values["recipe"] = "warm"  # recorded before --recipe, when warm was their default
  if "staggered_starts" not in record:  # recorded before it: every env started at step 0
    values["staggered_starts"] = False
  return RunConfig(**values)


def _made_warm(record: dict) -> bool:
  """Whether a config.json ``args`` from before ``--recipe`` ran a warm-started recipe: an
  adversarial learner on a task that had one, with its BC warm start on."""
  return (record.get("env") in recipes.WARM_START and record.get("algo") in
          ("gail", "cgail", "airl") and bool(record.get("init_from_bc")))


# Recipe settings added after runs were recorded, with the value that reproduces what
# those runs did: a record without one reads as having it.
ADDED_SETTINGS = {"hparams.ppo.policy_delay": 0.0, "init_from_bc": 0,
                  "ppo.staggered_starts": False,
                  "matmul_precision": None, "adversarial.disc_input": "state_action"}


def recipe_changes(cfg: RunConfig, recorded: dict) -> list[str]:
  """The recipe settings whose value now differs from a run's recorded ``recipe``
  (config.json), as "name: recorded -> now"; empty when the run can resume unchanged."""
  now = json.loads(json.dumps(recipe_record(cfg), default=str))

  def flat(tree, prefix=""):
    if isinstance(tree, dict):
      return {k: v for key in tree for k, v in flat(tree[key], f"{prefix}{key}.").items()}
    return {prefix[:-1]: tree}

  before, after = {**ADDED_SETTINGS, **flat(recorded)}, flat(now)
  return [f"{k}: {before.get(k)!r} -> {after.get(k)!r}"
          for k in sorted(set(before) | set(after)) if before.get(k) != after.get(k)]
