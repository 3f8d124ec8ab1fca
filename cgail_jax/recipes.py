"""Every default hyper-parameter, per algorithm and task, in one place.

- ``EXPERT``: the PPO that trains each task's expert (``experiments/train_expert.py``);
  ``BRAX_PPO`` turns brax's PPO choices on over it (``--ppo brax``).
- ``IMITATION``: what ``experiments/run.py`` trains gail, cgail and airl with: the
  generator's PPO sizes and scalars, the discriminator, the reward, episodes and budget,
  from a fresh policy; ``WARM_START``: the BC-warm-started ones (``--recipe warm``).
- ``BC``, ``DAGGER``: the supervised baselines.
- ``SMOKE``: the tiny sizes of ``--preset smoke``.

Why each value is what it is, and what else was tried: docs/history.md.
"""

from __future__ import annotations

import dataclasses

from cgail_jax.adversarial import AdversarialConfig, AdversarialHParams
from cgail_jax.ppo import PPOConfig, PPOHParams

TASKS = ("ant", "halfcheetah", "hopper", "swimmer", "walker2d", "pointmass")


# ---------------------------------------------------------------------------------------
# Experts (PPO on the true reward)


@dataclasses.dataclass(frozen=True)
class ExpertRecipe:
  """How an expert for one task is trained: PPO sizes, PPO scalars, a step budget."""

  config: PPOConfig
  hparams: PPOHParams
  total_steps: int


# The MJX tasks' policy: std as a softplus head (brax's), advantages before every epoch.
_POLICY = dict(policy_std="softplus", advantages_per_epoch=True)
_LOCOMOTION = PPOConfig(num_envs=4096, unroll_length=20, num_unrolls=4,
                        num_minibatches=32, num_epochs=8, **_POLICY)
EXPERT: dict[str, ExpertRecipe] = {
    "pointmass": ExpertRecipe(
        PPOConfig(num_envs=64, unroll_length=10, num_unrolls=2, num_minibatches=4,
                  num_epochs=4, policy_hidden=(32, 32), value_hidden=(64, 64)),
        PPOHParams(learning_rate=1e-3, entropy_cost=1e-3, discount=0.95), 200_000),
    # brax's published MJX Ant settings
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
    # discount 0.9999 as rl-baselines3-zoo's PPO Swimmer: at 0.995 PPO never left ~40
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
# scalars are kept): tanh-squashed actions, brax's lookahead advantages per minibatch,
# time-limit steps masked from the value loss, Adam eps 1e-8, a LeCun-uniform policy head.
BRAX_PPO = dict(policy_std="softplus", action_squash="tanh", advantages_per_epoch=False,
                advantages_per_minibatch=True, advantage_estimator="lookahead",
                truncation="mask", adam_eps=1e-8, policy_out_scale=1.0)
PPO_PRESETS = ("recipe", "brax")


def ppo_preset(preset: str) -> dict:
  """The PPOConfig fields a preset sets: none for "recipe", BRAX_PPO's for "brax". Raises
  ValueError for another preset."""
  if preset not in PPO_PRESETS:
    raise ValueError(f"--ppo must be one of {', '.join(PPO_PRESETS)}, got {preset!r}")
  return dict(BRAX_PPO) if preset == "brax" else {}


def expert_ppo(task: str, preset: str = "recipe") -> PPOConfig:
  """The task's expert PPOConfig with ``ppo_preset(preset)``'s fields over it."""
  return dataclasses.replace(EXPERT[task].config, **ppo_preset(preset))


# ---------------------------------------------------------------------------------------
# Adversarial imitation (gail, cgail, airl)


@dataclasses.dataclass(frozen=True)
class ImitationRecipe:
  """What ``run.py`` trains gail, cgail and airl with on one task.

  ``hparams`` holds the traced scalars (PPO's and the discriminator's; k and alpha are set
  per run), ``adversarial`` the discriminator's sizes and switches (``algo`` and the
  generator controller are set by ``run.py``), ``ppo`` the generator's sizes.
  """

  ppo: PPOConfig
  hparams: AdversarialHParams
  adversarial: AdversarialConfig
  total_steps: int
  fixed_horizon: bool = False  # train on episodes that run to the time limit (airl: always)
  init_from_bc: int = 0  # BC steps on the demos warm-starting the policy (0: off)
  # JAX's matmul precision for the whole run ("highest": full float32 on a GPU, whose
  # default may round to TF32); None leaves JAX's own setting
  matmul_precision: str | None = None


def _from_expert(task: str, total_steps: int, num_envs: int = 256,
                 policy_min_std: float | None = None, init_from_bc: int = 0,
                 learning_rate: float | None = None, entropy_cost: float | None = None,
                 grad_penalty: float = 0.0, **ppo_fields) -> ImitationRecipe:
  """The generator as the expert's PPO at ``num_envs`` (256: an iteration is 20,480 env
  steps, about 490 iterations in 1e7; the expert's 4096 envs give 30, too few for the
  discriminator and policy to meet), no reward scaling (the learned reward has its own), a
  256x256 discriminator. ``policy_min_std``: a floor on the policy's std, which the
  deterministic demos otherwise pull towards 0; ``init_from_bc``: BC steps warm-starting
  the policy; ``learning_rate``, ``entropy_cost``: the generator's (default: the expert's);
  ``grad_penalty``: the weight of a zero-centred gradient penalty on the discriminator
  (0: not built); ``ppo_fields``: other PPOConfig fields (docs/recipes.md)."""
  expert = EXPERT[task]
  ppo = dataclasses.replace(expert.config, num_envs=num_envs, **ppo_fields)
  if policy_min_std is not None:
    ppo = dataclasses.replace(ppo, policy_min_std=policy_min_std)
  ppo_hparams = dataclasses.replace(expert.hparams, reward_scale=1.0)
  if learning_rate is not None:
    ppo_hparams = dataclasses.replace(ppo_hparams, learning_rate=learning_rate)
  if entropy_cost is not None:
    ppo_hparams = dataclasses.replace(ppo_hparams, entropy_cost=entropy_cost)
  return ImitationRecipe(
      ppo=ppo,
      hparams=AdversarialHParams(ppo=ppo_hparams, disc_learning_rate=3e-4,
                                 grad_penalty=grad_penalty),
      adversarial=AdversarialConfig(disc_hidden=(256, 256), disc_updates=8,
                                    disc_batch_size=512,
                                    gradient_penalty=grad_penalty > 0),
      total_steps=total_steps, init_from_bc=init_from_bc)


# Budgets: 1e7 env steps as imitation's benchmark on Hopper; Swimmer 3e6 (where it was
# measured); on Ant, HalfCheetah and Walker2d what lets their 20-run command finish in one
# 10-minute GPU job. Every policy starts fresh (its parameters and input
# statistics without the demos; the discriminator alone sees them), as the paper's. The
# std floor of 0.2 on Hopper, Swimmer and Walker2d; on Ant it made every row worse
# (docs/recipes.md).
IMITATION: dict[str, ImitationRecipe] = {
    "pointmass": _from_expert("pointmass", 400_000, num_envs=64),
    # brax's PPO choices (its expert's) at 2048 envs x 10 steps: from a fresh policy it
    # learned fastest of those searched, in env steps and seconds (docs/recipes.md)
    "ant": _from_expert("ant", 20_000_000, num_envs=2048, unroll_length=10, num_unrolls=1,
                        **BRAX_PPO),
    # brax's PPO at Ant's 2048 x 10 with a gradient penalty of 10 (JaxIRL's weight) and
    # Ant's entropy cost: without the penalty no arm searched reached the expert
    # (docs/recipes.md)
    "halfcheetah": _from_expert("halfcheetah", 6_144_000, num_envs=2048, unroll_length=10,
                                num_unrolls=1, entropy_cost=1e-2, grad_penalty=10.0,
                                **BRAX_PPO),
    "hopper": _from_expert("hopper", 10_000_000, policy_min_std=0.2),
    "swimmer": _from_expert("swimmer", 3_000_000, policy_min_std=0.2),
    # Hopper's std floor at Ant's 2048 envs x 10 steps: from a fresh policy the expert's
    # own scalars held the expert steadiest of those searched (docs/recipes.md)
    "walker2d": _from_expert("walker2d", 11_468_800, num_envs=2048, unroll_length=10,
                             num_unrolls=1, policy_min_std=0.2),
}

WARM_BC_STEPS = 100_000  # BC steps (BC's recipe) that warm-start the policy in WARM_START
# The warm-started recipes (`--recipe warm`): the policy starts as BC's (WARM_BC_STEPS,
# BC's recipe) and PPO keeps BC's input statistics, whose drift undid the warm start; Ant's
# and Walker2d's held over seeds only at a tenth of the expert's step. HalfCheetah's runs
# at full float32 (under TF32 one seed's warm start failed) for 5e6 steps, to fit one
# 10-minute GPU job (docs/recipes.md).
WARM_START: dict[str, ImitationRecipe] = {
    "ant": _from_expert("ant", 10_000_000, init_from_bc=WARM_BC_STEPS,
                        normalize_observations=False, learning_rate=3e-5),
    "halfcheetah": dataclasses.replace(
        _from_expert("halfcheetah", 5_000_000, init_from_bc=WARM_BC_STEPS,
                     normalize_observations=False), matmul_precision="highest"),
    "walker2d": _from_expert("walker2d", 10_000_000, init_from_bc=WARM_BC_STEPS,
                             normalize_observations=False, learning_rate=3e-5),
}
RECIPE_KINDS = ("scratch", "warm")  # run.py's --recipe


def imitation(task: str, kind: str = "scratch") -> ImitationRecipe:
  """The task's adversarial recipe: ``IMITATION`` (from a fresh policy) or ``WARM_START``.
  Raises ValueError for an unknown kind, or "warm" on a task that has none."""
  if kind not in RECIPE_KINDS:
    raise ValueError(f"--recipe must be one of {', '.join(RECIPE_KINDS)}, got {kind!r}")
  if kind == "warm":
    if task not in WARM_START:
      raise ValueError(f"--recipe warm: {task} has no warm-started recipe (those of "
                       f"{', '.join(WARM_START)}); --init-from-bc N warm-starts its own")
    return WARM_START[task]
  return IMITATION[task]


DEFAULT_K = {"cgail": "1"}  # --k when not given; every other algorithm: 0
MATMUL_PRECISIONS = ("default", "high", "highest")  # JAX's names
DENSITY_STEPS = 10_000  # BC steps fitting the expert density of the generator controller


# ---------------------------------------------------------------------------------------
# BC and DAgger


@dataclasses.dataclass(frozen=True)
class BCRecipe:
  learning_rate: float
  batch_size: int
  steps: int = 100_000
  entropy_weight: float = 1e-3  # imitation's BC default
  l2_weight: float = 0.0


# HalfCheetah: imitation's tuned HalfCheetah BC step and batch; two of five seeds stayed
# at the random policy's level with the default
BC: dict[str, BCRecipe] = {
    **{task: BCRecipe(1e-3, 256) for task in TASKS},
    "halfcheetah": BCRecipe(8.1e-3, 64),
}


@dataclasses.dataclass(frozen=True)
class DAggerRecipe:
  num_envs: int = 256
  rollout_length: int = 200
  bc_steps_per_round: int = 500
  rounds: int = 20


DAGGER = DAggerRecipe()


# ---------------------------------------------------------------------------------------
# --preset smoke: the whole path in minutes on a CPU


SMOKE_PPO = dict(num_envs=8, unroll_length=5, num_unrolls=2, num_minibatches=2, num_epochs=1)
SMOKE_DISC = dict(disc_updates=2, disc_batch_size=64)
SMOKE_DENSITY_STEPS = 100
SMOKE_BC_STEPS = 20
SMOKE_DAGGER = DAggerRecipe(num_envs=8, rollout_length=20, bc_steps_per_round=5, rounds=2)
