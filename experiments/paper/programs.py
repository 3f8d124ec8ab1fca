"""The programs of one task's Table 1 run: which ``runner.run`` calls, with what settings,
in what order, and with what share of a deadline.

Budgets and settings are the runner's defaults unless a flag overrides them: every policy
starts fresh (``recipes.IMITATION`` for GAIL, C-GAIL and AIRL; ``recipes.BC``,
``recipes.DAGGER``); each task's settings and why they are what they are: docs/recipes.md.
The paper says it replicates HumanCompatibleAI imitation's tuned benchmark configs
(``benchmarking/example_*_seals_*_best_hp_eval.json``; for GAIL on Hopper ``total_timesteps``
1e7, ``demo_batch_size`` 128, 8 discriminator updates a round, lr 4.4e-5, 50 evaluation
episodes). Where ours differs in kind:

* the generator's PPO and the discriminator's batch and updates are the task's imitation
  recipe's (docs/recipes.md), not imitation's rollout and batch sizes; AIRL shares GAIL's
  discriminator settings where imitation tuned its own;
* AIRL alone trains on fixed-horizon episodes (``--fixed-horizon``: Ant, Hopper and
  Walker2d go on after a fall, as imitation's seals tasks do) and gives PPO the learned
  reward standardised by running statistics (``--normalize-reward``; imitation uses that
  output normalisation for GAIL and AIRL alike, but on fixed-horizon tasks: on our
  terminating ones a centred GAIL reward would pay for falling, so GAIL keeps the raw,
  positive -log(1 - D) of the paper). Evaluation is the standard task for every method;
* BC is ``recipes.BC``'s gradient steps, batch and lr (imitation: 20 epochs of batch 64 at
  a tuned lr); DAgger is ``recipes.DAGGER``'s rounds of min(num_envs, 256) envs x 200
  steps, beta halving per round (imitation: 1e5 env steps, beta decay 0.7); 64 evaluation
  episodes (imitation: 50);
* every program of a task runs at the matmul precision of the task's imitation recipe
  (``matmul_precision``), BC's and DAgger's too, so that the rows share it;
* the warm-started rows (``gail_warm``, ``cgail_warm``: one more program, the same k and
  seeds) start from BC's policy: the task's ``recipes.WARM_START`` recipe where it has one
  (``--recipe warm``, with its own precision), else its own recipe with the same BC warm
  start (``recipes.WARM_BC_STEPS``). They are what a user would also pick, not the paper's
  method, so the report's claims leave them out.

The budgets differ in unit, so each has its own flag: ``--total-steps`` (env steps of
GAIL, C-GAIL and AIRL), ``--bc-steps`` (BC gradient steps) and ``--dagger-steps`` (DAgger
env steps, rounds x envs x 200); one shared flag would hand BC 1e7 gradient steps and DAgger
195 rounds. The runner rounds each up to whole iterations per chunk.
"""

from __future__ import annotations

import dataclasses
import shlex
from pathlib import Path
from typing import NamedTuple

from cgail_jax import envs, recipes
from cgail_jax.data import experts
from cgail_jax.host import compile_cache
from cgail_jax.host.config import RunConfig

METHODS = ("cgail", "gail", "airl", "bc", "dagger", "gail_warm", "cgail_warm")
CGAIL_KS = (0.1, 1.0, 10.0)
_RUN = RunConfig()  # the runner's defaults
# Under a deadline each program gets a share of the time left, in proportion to these
# weights (its seconds alone on one card at Table 1's settings; docs/history.md) among the
# programs still to run, so none is starved; the paper's C-GAIL runs last, with what the
# others leave.
RUN_ORDER = ("bc", "dagger", "airl", "cgail_warm", "cgail")
PROGRAM_WEIGHTS = {"bc": 56.0, "dagger": 101.0, "airl": 131.0, "cgail": 200.0,
                   "cgail_warm": 200.0}  # cgail_warm: not measured; the same runs as cgail's
DEADLINE_MARGIN_S = 60.0
# BC and DAgger: Table 1 takes their final score; a few points draw their curves
BASELINE_EVAL_POINTS = 3


@dataclasses.dataclass
class Args:
  env: str = "hopper"
  """Task: ant, halfcheetah, hopper, swimmer, walker2d (or the pointmass probe)."""
  seeds: int = 5
  """Seeds per method (0 .. seeds-1), vmapped within each program."""
  total_steps: int | None = None
  """Env steps per GAIL, C-GAIL and AIRL run (None: the task's recipe)."""
  bc_steps: int | None = None
  """BC gradient steps per run (None: the runner's, 1e5)."""
  dagger_steps: int | None = None
  """DAgger env steps per run, rounds x envs x 200 (None: the runner's, 20 rounds)."""
  num_envs: int | None = None
  """Parallel environments per run (None: the task's recipe; DAgger uses at most 256)."""
  chunks: int = _RUN.chunks
  """Host-loop chunks per run; each ends with an evaluation, a point of curves.csv."""
  eval_episodes: int = _RUN.eval_episodes
  """Deterministic evaluation episodes per run after each chunk."""
  baseline_eval_points: int | None = BASELINE_EVAL_POINTS
  """BC's and DAgger's evaluations per run, spread over their chunks, the last always among
  them (run.py's --eval-points; None: after every chunk, as GAIL, C-GAIL and AIRL). The
  scores they take are those of evaluating every chunk: the final one is Table 1's."""
  policy_min_std: float | None = None
  """Floor of every method's policy std (None: each method's own, as run.py's
  --policy-min-std: the task's imitation recipe for GAIL, C-GAIL and AIRL, the expert's for
  BC and DAgger); given, the same for every method, so the comparison stays fair."""
  policy_init_std: float | None = None
  """Every method's starting policy std (None: softplus(0) + the floor; run.py's
  --policy-init-std)."""
  methods: tuple[str, ...] = METHODS
  """Methods to run: any of cgail (k = 0.1, 1, 10), gail, airl, bc, dagger, and gail_warm,
  cgail_warm: GAIL and C-GAIL (the same k and seeds) warm-started from BC's policy, in one
  more program (the task's --recipe warm where it has one, else its own recipe with the
  same BC warm start)."""
  warm_ks: tuple[float, ...] = CGAIL_KS
  """The k of cgail_warm's rows: all three, or the one a user would pick, chosen beforehand
  from earlier warm-started runs (fewer runs in the warm program, the same GAIL row)."""
  warm_bc_steps: int | None = None
  """BC steps warm-starting gail_warm's and cgail_warm's policy (None: the warm recipes',
  recipes.WARM_BC_STEPS)."""
  run_dirs: tuple[str, ...] = ()
  """PROGRAM=DIR: the run directory of PROGRAM (default <runs-dir>/PROGRAM), e.g. with
  --collect a committed run, cgail=results/from_scratch/hopper."""
  results: Path = Path("results/table1")
  """Results tree; this writes <results>/<env>/."""
  runs_dir: Path | None = None
  """Where the run directories go (None: runs/reproduce/<env>)."""
  force: bool = False
  """Replace an existing <results>/<env>/ (all of it, whatever --methods) and run dirs (with
  --collect: the tree only)."""
  compile_cache: compile_cache.Flag = True
  collect: bool = False
  """Train nothing: write <results>/<env>/ from the run directories already under --runs-dir
  (e.g. after experiments/run.py --resume continued them), one per --methods program."""
  max_seconds: float | None = None
  """Per program: stop after the chunk that passes this wall time, or before one that would
  (timed by the fastest chunk so far)."""
  deadline_seconds: float | None = None
  """Whole task: this many seconds from the start less DEADLINE_MARGIN_S (the writing, and
  slack) are shared among the programs, each program's --max-seconds cut to its
  PROGRAM_WEIGHTS share of what is left when it starts, so a task aims at one device
  command; bc, dagger, airl and the warm-started C-GAIL/GAIL run first and C-GAIL/GAIL
  last, with what they leave (RUN_ORDER). A program always runs one chunk, so it can overrun
  its share; the tree written after each program stays."""


class Method(NamedTuple):
  name: str             # results directory, e.g. "cgail_k0.1"
  method: str           # one of results_tree.METHODS
  k: float              # the k of the program's runs it takes
  label: str


class Program(NamedTuple):
  name: str             # run directory under runs_dir, e.g. "cgail"
  config: RunConfig
  methods: tuple[Method, ...]


def runs_dir(args: Args) -> Path:
  return args.runs_dir if args.runs_dir is not None else Path("runs") / "reproduce" / args.env


def plan(args: Args) -> list[Program]:
  """The programs ``args`` asks for, in run order; raises ValueError on a bad --methods."""
  unknown = [m for m in args.methods if m not in METHODS]
  if unknown or not args.methods or len(set(args.methods)) != len(args.methods):
    raise ValueError(f"--methods {' '.join(args.methods) or '(none)'}: expected distinct "
                     f"names among {', '.join(METHODS)}")
  # every row of a task at its imitation recipe's matmul precision (HalfCheetah: highest)
  recipe = recipes.IMITATION.get(args.env)
  common = dict(env=args.env, seeds=args.seeds, seed=0, num_envs=args.num_envs,
                chunks=args.chunks, eval_episodes=args.eval_episodes,
                max_seconds=args.max_seconds, force=args.force,
                policy_min_std=args.policy_min_std, policy_init_std=args.policy_init_std,
                matmul_precision=recipe.matmul_precision if recipe else None)
  root, chosen, programs = runs_dir(args), set(args.methods), []

  given = dict(spec.split("=", 1) for spec in args.run_dirs if "=" in spec)

  def add(name, algo, k, total, methods, eval_points=None, **fields):
    out = Path(given[name]) if name in given else root / name
    cfg = RunConfig(algo=algo, k=k, total_steps=total, out=out,
                    eval_points=eval_points, **{**common, **fields})
    programs.append(Program(name, cfg, tuple(methods)))

  def adversarial(name, cgail, gail, ks, label="", **fields):
    """The program whose k = 0 runs are GAIL's and the others C-GAIL's (each if chosen)."""
    shared = []
    if cgail in chosen:
      shared += [Method(f"{cgail}_k{k:g}", cgail, k, f"C-GAIL k={k:g}{label}") for k in ks]
    if gail in chosen:
      shared.append(Method(gail, gail, 0.0, f"GAIL{label}"))
    if shared:
      ks = ",".join(f"{k:g}" for k in sorted(m.k for m in shared))
      add(name, "cgail", ks, args.total_steps, shared, **fields)

  adversarial("cgail", "cgail", "gail", CGAIL_KS)
  adversarial("cgail_warm", "cgail_warm", "gail_warm", args.warm_ks,
              label=", warm-started from BC", **warm_start(args))
  if "airl" in chosen:
    add("airl", "airl", "0", args.total_steps, [Method("airl", "airl", 0.0, "AIRL")])
  if "bc" in chosen:
    add("bc", "bc", "0", args.bc_steps, [Method("bc", "bc", 0.0, "BC")],
        args.baseline_eval_points)
  if "dagger" in chosen:
    add("dagger", "dagger", "0", args.dagger_steps,
        [Method("dagger", "dagger", 0.0, "DAgger")], args.baseline_eval_points)
  return programs


def warm_start(args: Args) -> dict:
  """The RunConfig fields of the warm-started program: the task's warm recipe (with its own
  BC warm start and matmul precision) where it has one, else its own recipe with the warm
  recipes' BC warm start; ``--warm-bc-steps`` over either."""
  if args.env in recipes.WARM_START:
    return dict(recipe="warm", init_from_bc=args.warm_bc_steps,
                matmul_precision=recipes.WARM_START[args.env].matmul_precision)
  return dict(init_from_bc=args.warm_bc_steps or recipes.WARM_BC_STEPS)


def program_seconds(args: Args, elapsed: float, name: str,
                    pending: tuple[str, ...]) -> float | None:
  """The --max-seconds of program ``name``, ``elapsed`` seconds into the task, with
  ``pending`` (``name`` among them) still to run: its PROGRAM_WEIGHTS share of the deadline
  left (all of it for the last)."""
  if args.deadline_seconds is None:
    return args.max_seconds
  left = max(0.0, args.deadline_seconds - elapsed - DEADLINE_MARGIN_S)
  left *= PROGRAM_WEIGHTS[name] / sum(PROGRAM_WEIGHTS[p] for p in pending)
  return left if args.max_seconds is None else min(args.max_seconds, left)


def check(args: Args, programs: list[Program]) -> None:
  """Everything a user can get wrong, before any training: raises with one line."""
  envs.task_spec(args.env)
  task_dir = args.results / args.env
  if args.deadline_seconds is not None and args.deadline_seconds <= 0:
    raise ValueError("--deadline-seconds must be > 0")
  if (not args.warm_ks or len(set(args.warm_ks)) != len(args.warm_ks)
      or any(k not in CGAIL_KS for k in args.warm_ks)):
    raise ValueError(f"--warm-ks {' '.join(f'{k:g}' for k in args.warm_ks) or '(none)'}: "
                     f"expected distinct values among {', '.join(f'{k:g}' for k in CGAIL_KS)}")
  names = [spec.split("=", 1)[0] for spec in args.run_dirs]
  for spec in args.run_dirs:
    name, _, folder = spec.partition("=")
    if not folder or name not in {p.name for p in programs} or names.count(name) > 1:
      raise ValueError(f"--run-dirs {spec}: expected PROGRAM=DIR, once per program, PROGRAM "
                       f"among this plan's {', '.join(p.name for p in programs)}")
    inside = Path(folder).resolve()
    if inside == task_dir.resolve() or task_dir.resolve() in inside.parents:  # as --runs-dir's
      raise ValueError(f"--run-dirs {spec}: the {name} program's run directory is inside "
                       f"{task_dir}, where every folder is read as a method; pick another")
  if args.warm_bc_steps is not None and args.warm_bc_steps < 1:
    raise ValueError("--warm-bc-steps must be >= 1: the warm-started rows start from BC's "
                     "policy")
  if task_dir.exists() and not args.force:
    raise FileExistsError(f"{task_dir}: results exist (pass --force to replace them, or "
                          "another --results)")
  root = runs_dir(args).resolve()
  if root == task_dir.resolve() or task_dir.resolve() in root.parents:
    raise ValueError(f"--runs-dir {runs_dir(args)} is inside {task_dir}, where every folder "
                     "is read as a method; pick another")
  for p in programs:
    p.config.validate()
    out = p.config.out
    if out.exists() and any(out.iterdir()) and not args.force and not args.collect:
      raise FileExistsError(f"{out}: run directory exists (pass --force to replace it, or "
                            "another --runs-dir)")
  if not args.collect and any(p.config.algo == "dagger" for p in programs):
    path = experts.default_dir(args.env) / experts.EXPERT_JSON
    if not path.is_file():
      raise FileNotFoundError(f"{path}: DAgger needs the task's expert (train it with "
                              "experiments/train_expert.py, or drop dagger from --methods)")


def as_command(args: Args) -> str:
  """The experiments/reproduce.py command line of ``args`` (flags that differ from the
  defaults only)."""
  parts, default = ["python", "experiments/reproduce.py"], Args()
  for f in dataclasses.fields(Args):
    value = getattr(args, f.name)
    if value == getattr(default, f.name):
      continue
    flag = "--" + f.name.replace("_", "-")
    if isinstance(value, bool):
      parts.append(flag if value else f"--no-{flag[2:]}")
    elif isinstance(value, tuple):
      parts += [flag, *map(str, value)]
    else:
      parts += [flag, str(value)]
  return shlex.join(parts)

