"""The flags of ``experiments/run.py``, typed; each field's docstring is its --help."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Annotated, Literal

import tyro

from cgail_jax import recipes
from cgail_jax.host import compile_cache

ALGOS = ("gail", "cgail", "airl", "bc", "dagger")
# A field whose docstring says its default: without this tyro adds "(default: None)" to it.
DEFAULT_IN_DOC = tyro.conf.arg(help_behavior_hint="")


@dataclasses.dataclass(frozen=True)
class RunConfig:
  """run.py's flags as given; ``settings.resolve`` makes them, with the task's recipes, the
  run's ``Settings``."""

  env: str = "hopper"
  """Task: ant, halfcheetah, hopper, swimmer, walker2d, pointmass (a CPU-sized probe),
  playground:<Name> (MuJoCo Playground's, e.g. playground:CheetahRun) or module:factory (your
  own env; docs/usage.md)."""
  algo: str = "cgail"
  """gail (k = 0), cgail (controlled GAIL, eq. 31), airl, bc or dagger."""
  k: Annotated[str | None, DEFAULT_IN_DOC] = None
  """Controller gain(s), comma separated, e.g. 0.1,1,10: every value runs in one vmapped
  program. Used by cgail and airl (controlled AIRL when > 0); gail is 0. Default: 1 for
  cgail, 0 (plain AIRL, plain GAIL) for airl and gail."""
  alpha: str = "0"
  """Generator controller gain(s) (eq. 19), comma separated; every (k, alpha) runs in one
  vmapped program. 0: off, the paper's D-only controlled GAIL; < 0: negative feedback
  towards a Gaussian fitted to the demos (cgail only; see cgail_jax/generator_control.py)."""
  density_steps: Annotated[int | None, DEFAULT_IN_DOC] = None
  """BC steps (of --bc-batch-size, at --bc-learning-rate) fitting the expert density that
  --alpha needs (default 10000; smoke: 100)."""
  seeds: int = 1
  """Seeds per (k, alpha) (seed, seed+1, ...), vmapped in the same program."""
  seed: int = 0
  """First seed."""
  recipe_from: Annotated[str | None, DEFAULT_IN_DOC] = None
  """A task not built in: the built-in task whose recipes (imitation, BC) it trains with
  (default: the env's recipe_from, else hopper's if it may terminate, halfcheetah's if it
  never does; docs/usage.md)."""
  recipe: Literal["scratch", "warm"] = "scratch"
  """The adversarial learners' recipe (gail, cgail, airl): scratch, from a fresh policy as
  the paper trains; warm, the BC-warm-started recipes of Ant, HalfCheetah and Walker2d
  (BC's policy and input statistics, a smaller PPO step on Ant and Walker2d, full float32
  on HalfCheetah; docs/recipes.md). Other flags override single fields of either."""
  preset: Literal["default", "smoke"] = "default"
  """smoke: a tiny run (8 envs, a few iterations) that exercises the whole path on a CPU."""
  total_steps: int | None = None
  """Environment steps per run (bc: gradient steps; dagger: rounds x envs x rollout)."""
  num_envs: Annotated[int | None, DEFAULT_IN_DOC] = None
  """Parallel environments per run (default: the task's recipe; 256 for gail, cgail and
  airl on the MJX tasks)."""
  chunks: int = 20
  """Host-loop chunks: logging, evaluation and a checkpoint happen between chunks."""
  eval_episodes: int = 64
  """Deterministic evaluation episodes per run after each chunk."""
  eval_points: int | None = None
  """Evaluate after this many chunks only, spread evenly, the last always among them (and
  the one a time limit or signal stops after); None: after every chunk. Each evaluation has
  the key it has when every chunk is evaluated, so the scores it takes are the same."""
  learning_rate: Annotated[float | None, DEFAULT_IN_DOC] = None
  """PPO learning rate (default: the task's recipe)."""
  entropy_cost: Annotated[float | None, DEFAULT_IN_DOC] = None
  """PPO entropy bonus (default: the task's recipe)."""
  policy_min_std: Annotated[float | None, DEFAULT_IN_DOC] = None
  """Floor of the policy's std (default: the task's recipe, 1e-3): softplus(x) + floor (a
  vector std is clamped at it), a lower bound on the policy's entropy, which deterministic
  demos otherwise pull down (results/table1/policy_min_std/README.md)."""
  policy_init_std: Annotated[float | None, DEFAULT_IN_DOC] = None
  """The policy's std at the start, above the floor (default: the recipes' softplus std
  starts at softplus(0) + the floor, 0.69 at their 1e-3, so a larger --policy-min-std also
  raises the start: 0.89 at 0.2; this keeps the two apart)."""
  disc_learning_rate: Annotated[float | None, DEFAULT_IN_DOC] = None
  """The discriminator's Adam step (default: the task's recipe)."""
  disc_updates: Annotated[int | None, DEFAULT_IN_DOC] = None
  """Discriminator minibatch steps per training iteration (default: the task's recipe)."""
  disc_batch_size: Annotated[int | None, DEFAULT_IN_DOC] = None
  """Expert (and as many policy) samples per discriminator step (default: the task's
  recipe)."""
  bc_batch_size: Annotated[int | None, DEFAULT_IN_DOC] = None
  """BC's (and DAgger's) minibatch (default: the task's recipe: 256, HalfCheetah 64)."""
  bc_learning_rate: Annotated[float | None, DEFAULT_IN_DOC] = None
  """BC's (and DAgger's) Adam step (default: the task's recipe: 1e-3, HalfCheetah 8.1e-3)."""
  bc_entropy_weight: Annotated[float | None, DEFAULT_IN_DOC] = None
  """BC's (and DAgger's) entropy bonus on the policy (default: the recipe's, 1e-3)."""
  bc_l2_weight: Annotated[float | None, DEFAULT_IN_DOC] = None
  """BC's (and DAgger's) L2 penalty on the policy parameters (default: the recipe's, 0)."""
  dagger_rounds_steps: Annotated[int | None, DEFAULT_IN_DOC] = None
  """BC steps per DAgger round (default: the recipe's, 500)."""
  staggered_starts: Annotated[bool | None, DEFAULT_IN_DOC] = None
  """Start each training env's first episode at a random step of the time limit, so the
  envs do not all restart in the same iteration (default: the task's: on for Playground's
  tasks, off for the built-in ones; a module:factory env's staggered_starts, else off)."""
  fixed_horizon: Annotated[bool | None, DEFAULT_IN_DOC] = None
  """Train on episodes that always run to the 1000-step limit (Ant, Hopper, Walker2d keep
  stepping after a fall; brax's terminate_when_unhealthy=False), as seals' tasks, the
  paper's. Evaluation always uses the standard, terminating task. Default: on for airl,
  whose signed reward makes ending an episode early pay on a terminating task, off
  otherwise: at the recipes tuned on the terminating tasks GAIL's discriminator saturates
  at the fixed horizon (docs/dynamics.md)."""
  normalize_reward: Annotated[bool | None, DEFAULT_IN_DOC] = None
  """Give PPO the learned reward standardised by its running mean and std (HumanCompatibleAI
  imitation's RunningNorm output layer). Default: on for airl, off otherwise: a centred
  reward is signed, which on a terminating task pays for falling."""
  init_from_bc: Annotated[int | None, DEFAULT_IN_DOC] = None
  """Warm-start the adversarial policy with this many BC steps on the demos (default: the
  task's recipe; 0: off). The value network starts fresh."""
  policy_delay: Annotated[int | None, DEFAULT_IN_DOC] = None
  """PPO iterations at the start that train the value network alone, the policy held
  (default: the task's recipe, 0): a warm-started policy waits for a fitted critic."""
  matmul_precision: Annotated[str | None, DEFAULT_IN_DOC] = None
  """JAX's matmul precision for the whole run: highest is full float32, which a GPU may
  round to TF32; high and default are JAX's other levels (if not given: the task's recipe
  for gail, cgail and airl, highest on HalfCheetah; otherwise JAX's own setting)."""
  devices: Annotated[int | None, DEFAULT_IN_DOC] = None
  """Devices to spread the runs over (default: every device JAX sees). Many runs are split
  across devices; a single run splits its environments, averaging the gradients."""
  distributed: bool = False
  """One process of a multi-host run: every host runs the same command with this flag
  (jax.distributed.initialize; on SLURM, Open MPI or a TPU pod it finds the cluster
  itself). Process 0 writes the run directory: put --out on a filesystem all hosts see."""
  coordinator_address: str | None = None
  """With --distributed outside such a cluster: process 0's host:port, on every host."""
  num_processes: int | None = None
  """With --distributed outside such a cluster: how many processes (hosts) take part."""
  process_id: int | None = None
  """With --distributed outside such a cluster: this process's index, 0 on the coordinator."""
  demos: Annotated[Path | None, DEFAULT_IN_DOC] = None
  """Demonstration file (default data/demos/<env>.npz)."""
  out: Annotated[Path | None, DEFAULT_IN_DOC] = None
  """Run directory (default runs/<env>-<algo>-<time>)."""
  resume: Path | None = None
  """Continue the run in this directory (its config.json wins over the other flags)."""
  max_seconds: float | None = None
  """Stop after the chunk that passes this wall time, counted from the run's start (set-up,
  compilation and evaluations included), or before one that would (timed by the fastest
  chunk so far, with the final evaluation after the loop timed by the longest one so far);
  --resume continues."""
  force: bool = False
  """Replace an existing --out directory."""
  compile_cache: compile_cache.Flag = True

  def ks(self) -> list[float]:
    values = _numbers("k", self.k if self.k is not None else recipes.DEFAULT_K.get(self.algo, "0"))
    if any(v < 0 for v in values):
      raise ValueError(f"--k {self.k}: the controller gain must be >= 0")
    return values

  def alphas(self) -> list[float]:
    return _numbers("alpha", self.alpha)

  def validate(self) -> None:
    if self.algo not in ALGOS:
      raise ValueError(f"unknown algorithm {self.algo!r}; valid: {', '.join(ALGOS)}")
    if self.recipe != "scratch":
      if self.algo in ("bc", "dagger"):
        raise ValueError(f"--recipe {self.recipe}: {self.algo} has no adversarial recipe")
      if self.env in recipes.IMITATION:  # an unknown task gets its own line elsewhere
        recipes.imitation(self.env, self.recipe)  # a task without a warm one: this line
    ks = self.ks()
    if self.algo == "gail" and any(v != 0 for v in ks):
      raise ValueError("--algo gail is k = 0; use --algo cgail for k > 0")
    if any(a != 0 for a in self.alphas()) and self.algo != "cgail":
      raise ValueError(f"--alpha {self.alpha}: the generator controller runs with "
                       f"--algo cgail only (got --algo {self.algo}); use --alpha 0")
    for name in ("seeds", "chunks", "eval_episodes", "eval_points", "disc_updates",
                 "disc_batch_size", "bc_batch_size", "dagger_rounds_steps"):
      if getattr(self, name) is not None and getattr(self, name) < 1:
        raise ValueError(f"--{name.replace('_', '-')} must be >= 1")
    if self.total_steps is not None and self.total_steps < 1:
      raise ValueError("--total-steps must be >= 1")
    if self.policy_min_std is not None and not 0 < self.policy_min_std < 1:
      raise ValueError(f"--policy-min-std must be in (0, 1), got {self.policy_min_std}")
    if self.policy_init_std is not None and not (
        math.isfinite(self.policy_init_std)
        and self.policy_init_std > (self.policy_min_std or 0.0)):
      raise ValueError(f"--policy-init-std must be a finite number above the std's floor "
                       f"(--policy-min-std), got {self.policy_init_std}")
    if self.seed < 0:  # PRNGKey(-1) wraps to PRNGKey(2**32 - 1): two labels, one run
      raise ValueError("--seed must be >= 0")
    if self.disc_learning_rate is not None and not self.disc_learning_rate > 0:
      raise ValueError("--disc-learning-rate must be > 0")
    if self.bc_learning_rate is not None and not self.bc_learning_rate > 0:
      raise ValueError("--bc-learning-rate must be > 0")
    if (self.bc_entropy_weight or 0) < 0 or (self.bc_l2_weight or 0) < 0:
      raise ValueError("--bc-entropy-weight and --bc-l2-weight must be >= 0")
    if self.init_from_bc is not None and self.init_from_bc < 0:
      raise ValueError("--init-from-bc must be >= 0")
    if self.policy_delay is not None and self.policy_delay < 0:
      raise ValueError("--policy-delay must be >= 0")
    if self.density_steps is not None and self.density_steps < 1:
      raise ValueError("--density-steps must be >= 1")
    if (self.matmul_precision is not None
        and self.matmul_precision not in recipes.MATMUL_PRECISIONS):
      raise ValueError(f"--matmul-precision must be one of "
                       f"{', '.join(recipes.MATMUL_PRECISIONS)}, got {self.matmul_precision!r}")
    if self.fixed_horizon and self.algo == "bc":
      raise ValueError("--fixed-horizon: bc never steps an environment while training")
    if self.normalize_reward and self.algo in ("bc", "dagger"):
      raise ValueError(f"--normalize-reward: {self.algo} learns no reward")
    cluster = (self.coordinator_address, self.num_processes, self.process_id)
    if not self.distributed and any(v is not None for v in cluster):
      raise ValueError("--coordinator-address, --num-processes and --process-id need "
                       "--distributed")


def _numbers(flag: str, text: str) -> list[float]:
  """The finite numbers of a comma-separated flag value; a ValueError naming the flag."""
  try:
    values = [float(v) for v in text.split(",") if v.strip()]
  except ValueError:
    raise ValueError(f"--{flag} {text!r}: expected numbers separated by commas") from None
  if not values:
    raise ValueError(f"--{flag} needs at least one value")
  if not all(math.isfinite(v) for v in values):
    raise ValueError(f"--{flag} {text}: expected finite numbers")
  return values
