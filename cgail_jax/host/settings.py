"""A run's configuration resolved once: ``run.py``'s flags, the task's recipes and the
overrides the flags make, as one frozen ``Settings`` that build, the runner and config.json
(``records``) read. Nothing downstream asks the flags or the recipes again.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import sys

import jax

from cgail_jax import envs, networks, recipes
from cgail_jax.host.config import RunConfig
from cgail_jax.ppo import PPOConfig

ADVERSARIAL = ("gail", "cgail", "airl")


@dataclasses.dataclass(frozen=True)
class Settings:
  """Everything a run trains with. ``flags`` are the command's, validated; the rest is
  what they resolve to."""

  flags: RunConfig
  spec: envs.TaskSpec             # the task's sizes, termination and time limit
  recipe_task: str                # the built-in task whose recipes it trains with
  imitation: recipes.ImitationRecipe  # the adversarial learners', under the flags and preset
  bc: recipes.BCRecipe            # BC's (and DAgger's, and a warm start's), under the flags
  dagger: recipes.DAggerRecipe
  runs: tuple[tuple[float, float, int], ...]  # every run's (k, alpha, seed), seeds innermost
  generator_control: bool         # u2 is built: some alpha != 0
  density_steps: int              # BC steps fitting u2's expert density
  fixed_horizon: bool             # the training env steps on through terminations
  normalize_reward: bool          # PPO sees the standardised learned reward
  matmul_precision: str | None    # JAX's for the whole run; None: JAX's own setting

  @property
  def adversarial(self) -> bool:
    """gail, cgail or airl: a learner that trains on ``imitation``."""
    return self.flags.algo in ADVERSARIAL

  @property
  def labels(self) -> list[str]:
    """Every run's name in metrics.csv and eval.json, ``runs``' order."""
    return [run_label(k, a, s, self.generator_control) for k, a, s in self.runs]

  @property
  def bc_policy(self) -> PPOConfig:
    """The policy BC fits: the generator's (a warm start must match it), but BC and DAgger
    on their own keep the expert's std floor unless --policy-min-std says otherwise: the
    imitation recipes' floor is for the adversarial learners' exploration."""
    ppo = self.imitation.ppo
    if not self.adversarial and self.flags.policy_min_std is None:
      floor = recipes.EXPERT[self.recipe_task].config.policy_min_std
      return dataclasses.replace(ppo, policy_min_std=floor)
    return ppo

  def precision(self):
    """A context in which JAX traces at the run's matmul precision."""
    if self.matmul_precision is None:
      return contextlib.nullcontext()
    return jax.default_matmul_precision(self.matmul_precision)


def resolve(flags: RunConfig, imitation: recipes.ImitationRecipe | None = None) -> Settings:
  """``flags`` validated and resolved; ``imitation``: the adversarial recipe to train with
  in place of the task's under the flags (a search's variant of it; what follows from the
  recipe, such as the fixed horizon, follows from this one)."""
  flags.validate()
  task = envs.recipe_task(flags.env, flags.recipe_from)
  recipe = imitation or imitation_recipe(flags)
  algo = flags.algo
  bc_flags = {"learning_rate": flags.bc_learning_rate, "batch_size": flags.bc_batch_size,
              "entropy_weight": flags.bc_entropy_weight, "l2_weight": flags.bc_l2_weight}
  smoke = flags.preset == "smoke"
  dagger = recipes.SMOKE_DAGGER if smoke else recipes.DAGGER
  if flags.dagger_rounds_steps is not None:
    dagger = dataclasses.replace(dagger, bc_steps_per_round=flags.dagger_rounds_steps)
  control = any(a != 0 for a in flags.alphas())
  ks = flags.ks() if algo in ("cgail", "airl") else [0.0]
  alphas = flags.alphas() if control else [0.0]
  by_recipe = algo in ("gail", "cgail")  # airl's reward and horizon are its own
  return Settings(
      flags=flags, spec=envs.task_spec(flags.env), recipe_task=task, imitation=recipe,
      bc=dataclasses.replace(recipes.BC[task],
                             **{k: v for k, v in bc_flags.items() if v is not None}),
      dagger=dagger,
      runs=tuple((k, a, flags.seed + j) for k in ks for a in alphas for j in range(flags.seeds)),
      generator_control=control,
      density_steps=flags.density_steps or (recipes.SMOKE_DENSITY_STEPS if smoke
                                            else recipes.DENSITY_STEPS),
      fixed_horizon=_first(flags.fixed_horizon,
                           recipe.fixed_horizon if by_recipe else algo == "airl"),
      normalize_reward=_first(flags.normalize_reward, recipe.adversarial.normalize_reward
                              if by_recipe else algo == "airl"),
      matmul_precision=_first(flags.matmul_precision,
                              recipe.matmul_precision if algo in ADVERSARIAL else None))


def _first(flag, otherwise):
  return otherwise if flag is None else flag


def imitation_recipe(flags: RunConfig) -> recipes.ImitationRecipe:
  """The task's adversarial recipe of kind ``--recipe`` (``recipes.imitation``) with the
  other flags (and ``--preset smoke``) over it."""
  recipe = recipes.imitation(envs.recipe_task(flags.env, flags.recipe_from), flags.recipe)
  ppo_cfg, adv_cfg = recipe.ppo, recipe.adversarial
  if flags.preset == "smoke":
    ppo_cfg = dataclasses.replace(ppo_cfg, **recipes.SMOKE_PPO)
    adv_cfg = dataclasses.replace(adv_cfg, **recipes.SMOKE_DISC)
    if recipe.init_from_bc:
      recipe = dataclasses.replace(recipe, init_from_bc=recipes.SMOKE_BC_STEPS)
  if flags.num_envs is not None:
    ppo_cfg = dataclasses.replace(ppo_cfg, num_envs=flags.num_envs)
  if flags.policy_min_std is not None:
    ppo_cfg = dataclasses.replace(ppo_cfg, policy_min_std=flags.policy_min_std)
  staggered = _first(flags.staggered_starts, envs.task_spec(flags.env).staggered_starts)
  if staggered != ppo_cfg.staggered_starts:
    ppo_cfg = dataclasses.replace(ppo_cfg, staggered_starts=staggered)
  if flags.policy_init_std is not None:  # above the recipe's floor too, not only the flag's
    networks.check_init_std(flags.policy_init_std, ppo_cfg.policy_min_std, "--policy-init-std")
    ppo_cfg = dataclasses.replace(ppo_cfg, policy_init_std=flags.policy_init_std)
  disc = {k: getattr(flags, k) for k in ("disc_updates", "disc_batch_size")
          if getattr(flags, k) is not None}
  adv_cfg = dataclasses.replace(adv_cfg, **disc)
  ppo_flags = {k: getattr(flags, k) for k in ("learning_rate", "entropy_cost", "policy_delay")
               if getattr(flags, k) is not None}
  hparams = recipe.hparams.replace(ppo=dataclasses.replace(recipe.hparams.ppo, **ppo_flags))
  if flags.disc_learning_rate is not None:
    hparams = hparams.replace(disc_learning_rate=flags.disc_learning_rate)
  given = {k: getattr(flags, k) for k in ("init_from_bc", "matmul_precision")
           if getattr(flags, k) is not None}
  return dataclasses.replace(recipe, ppo=ppo_cfg, hparams=hparams, adversarial=adv_cfg,
                             **given)


def run_label(k: float, alpha: float, seed: int, with_alpha: bool) -> str:
  return f"k={k:g},alpha={alpha:g},seed={seed}" if with_alpha else f"k={k:g},seed={seed}"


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
