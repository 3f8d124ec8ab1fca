"""Training a PPO expert for one task (``experiments/train_expert.py``): its flags, the PPO
the task's recipe gives under them, and the run through the runner's host path (run
directory, checkpoints, interruptions, the host loop); the policy of the best (or last)
chunk is saved as the expert.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import sys
import time
from pathlib import Path
from typing import Annotated, Callable

import jax
import numpy as np

from cgail_jax import envs, evaluation, recipes
from cgail_jax.envs import nonfinite
from cgail_jax.data import experts
from cgail_jax.host import cli, compile_cache, interrupts, loop, records, rundir, runner
from cgail_jax.host.config import DEFAULT_IN_DOC
from cgail_jax.host.settings import announce_recipe_from, check_num_envs
from cgail_jax.ppo import PPO, PPOConfig
from cgail_jax.step import iterations_per_chunk, make_chunk

SCRIPT = Path(__file__).resolve().parents[2] / "experiments" / "train_expert.py"


@dataclasses.dataclass
class Args:
  env: str = "hopper"
  """Task: ant, halfcheetah, hopper, swimmer, walker2d, pointmass (a CPU-sized probe),
  playground:<Name> (MuJoCo Playground's) or module:factory (your own env; its expert
  recipe is the closest built-in task's, docs/usage.md)."""
  recipe_from: Annotated[str | None, DEFAULT_IN_DOC] = None
  """A task not built in: the built-in task whose expert recipe it trains with (default: the
  env's recipe_from, else hopper's if it may terminate, halfcheetah's if it never does)."""
  seed: int = 0
  """The run's seed."""
  total_steps: Annotated[int | None, DEFAULT_IN_DOC] = None
  """Environment steps to train for (default: the task's recipe, cgail_jax/recipes.py)."""
  num_envs: Annotated[int | None, DEFAULT_IN_DOC] = None
  """Parallel environments (default: the recipe's)."""
  chunks: int = 20
  """Host-loop chunks: evaluation, logging and a checkpoint happen between chunks."""
  eval_episodes: int = 128
  """Episodes of the deterministic evaluation after each chunk."""
  solver: str = "tuned"
  """MJX solver settings: tuned (this project's) or brax (brax's own)."""
  learning_rate: Annotated[float | None, DEFAULT_IN_DOC] = None
  """PPO's learning rate (default: the task's recipe)."""
  entropy_cost: Annotated[float | None, DEFAULT_IN_DOC] = None
  """PPO's entropy bonus (default: the task's recipe)."""
  discount: Annotated[float | None, DEFAULT_IN_DOC] = None
  """The return's discount (default: the task's recipe)."""
  reward_scale: Annotated[float | None, DEFAULT_IN_DOC] = None
  """The factor on the task's reward (default: the task's recipe)."""
  ppo: str = "recipe"
  """PPO variant: recipe (the task's, in cgail_jax/recipes.py, as the shipped experts were
  trained) or brax (brax's PPO choices: tanh actions, per-minibatch lookahead advantages,
  masked truncation, Adam eps 1e-8, LeCun output init; level with brax's PPO on Ant at 4096
  envs, docs/history.md). The flags below apply after it."""
  policy_std: Annotated[str | None, DEFAULT_IN_DOC] = None
  """Policy std parametrisation: vector (state-independent) or softplus (a head of the
  policy MLP, as brax's PPO); default: the recipe's."""
  action_squash: Annotated[str | None, DEFAULT_IN_DOC] = None
  """How Gaussian samples become actions: clip (to [-1, 1]) or tanh (brax's PPO, with the
  tanh Jacobian in the entropy); default: the recipe's. Saved in expert.json."""
  advantages: Annotated[str | None, DEFAULT_IN_DOC] = None
  """When PPO recomputes advantages and value targets: iteration (once, before the
  epochs), epoch (before every epoch) or minibatch (for every minibatch, brax's; better on
  Ant at 1024-4096 envs, docs/history.md); default: the recipe's."""
  out: Annotated[Path | None, DEFAULT_IN_DOC] = None
  """Run directory (default runs/experts/<env>-s<seed>-<time>)."""
  resume: Path | None = None
  """Continue the run in this directory (its config.json wins over other flags)."""
  save_expert: Path | None = None
  """Also write the final expert here, e.g. data/experts/hopper (refused if present, unless --force)."""
  max_seconds: float | None = None
  """Stop after the chunk that passes this wall time, counted from the run's start (set-up,
  compilation and evaluations included), or before one that would (timed by the fastest
  chunk so far, with the final evaluation after the loop timed by the longest one so far);
  --resume continues."""
  force: bool = False
  """Replace an existing --out run directory or --save-expert directory."""
  compile_cache: compile_cache.Flag = True
  keep: str = "best"
  """Which policy becomes the expert: best (the chunk with the highest evaluation return
  among the chunks this invocation ran; re-evaluated with fresh episodes for expert.json) or
  last (the final state). If training diverges, the chosen one of the good chunks is saved
  before the run exits with status 3."""


def build(args: Args):
  task = envs.recipe_task(args.env, args.recipe_from)
  recipe = recipes.EXPERT[task]
  config = recipes.expert_ppo(task, args.ppo)
  if args.num_envs is not None:
    config = dataclasses.replace(config, num_envs=args.num_envs)
  if args.policy_std is not None:
    config = dataclasses.replace(config, policy_std=args.policy_std)
  if args.action_squash is not None:
    config = dataclasses.replace(config, action_squash=args.action_squash)
  if args.advantages is not None:
    if args.advantages not in ADVANTAGES:
      raise ValueError(f"--advantages must be one of {', '.join(ADVANTAGES)}, "
                       f"got {args.advantages!r}")
    config = dataclasses.replace(
        config, advantages_per_epoch=args.advantages == "epoch",
        advantages_per_minibatch=args.advantages == "minibatch")
  check_num_envs(config, args.num_envs is not None)
  config.validate()
  overrides = {k: getattr(args, k) for k in
               ("learning_rate", "entropy_cost", "discount", "reward_scale")
               if getattr(args, k) is not None}
  hparams = dataclasses.replace(recipe.hparams, **overrides)
  total = args.total_steps or recipe.total_steps
  iters = iterations_per_chunk(total, config.steps_per_iteration, args.chunks)
  return config, hparams, iters


def _settings_dict(task: str, solver: str):
  settings = envs.solver.resolve(task, solver)
  return settings.as_dict() if settings is not None else None


def main(args: Args) -> None:
  began = time.time()  # --max-seconds counts the set-up too
  commit = cli.git_commit()  # the code this process runs; the checkout may move on meanwhile
  interrupts.forget()
  if args.resume is not None:
    run = rundir.RunDir.open(args.resume)
    saved = run.config
    args = dataclasses.replace(Args(**{k: v for k, v in saved["args"].items()}),
                               resume=args.resume, max_seconds=args.max_seconds,
                               save_expert=args.save_expert, force=args.force)
  spec = envs.task_spec(args.env)
  if args.chunks < 1 or args.eval_episodes < 1:
    raise ValueError("--chunks and --eval-episodes must be >= 1")
  if args.keep not in KEEP:
    raise ValueError(f"--keep must be one of {', '.join(KEEP)}, got {args.keep!r}")
  if args.save_expert is not None and args.save_expert.exists() and not args.force:
    raise FileExistsError(f"{args.save_expert}: expert directory exists (pass --force)")
  for flag, path in (("--out", args.out if args.resume is None else None),
                     ("--save-expert", args.save_expert)):
    if path is not None:
      rundir.check_creatable(path, flag)
  config, hparams, iters = build(args)
  if args.resume is not None and "ppo_config" in saved:
    # The network the run was started with, even if the recipe has changed since (fields
    # added later take their defaults, which are what older runs used).
    fields = {k: tuple(v) if isinstance(v, list) else v
              for k, v in saved["ppo_config"].items()}
    config = PPOConfig(**fields)
    iters = saved.get("iterations_per_chunk", iters)
  if args.resume is None:
    name = envs.file_name(args.env)
    out = args.out or Path("runs/experts") / f"{name}-s{args.seed}-{cli.timestamp()}"
    record = {"args": {k: (str(v) if isinstance(v, Path) else v)
                       for k, v in dataclasses.asdict(args).items()},
              "ppo_config": dataclasses.asdict(config),
              "ppo_hparams": dataclasses.asdict(hparams),
              "iterations_per_chunk": iters, "commit": commit,
              "device": cli.device_description(),
              **records.recipe_from_record(args.env, args.recipe_from)}
    run = rundir.RunDir.create(out, record, force=args.force)
  resume_args = (["--save-expert", str(args.save_expert)] if args.save_expert else []) + (
      ["--force"] if args.force and args.save_expert else [])
  resume_command = runner.announce(run, SCRIPT, *resume_args)
  announce_recipe_from(args.env, args.recipe_from)

  raw_env = envs.make(args.env, args.solver)
  ppo = PPO.create(config, envs.wrap_for_training(raw_env, spec.episode_length),
                   raw_env.action_size)
  hp = hparams.as_arrays()
  chunk = make_chunk(lambda h, s, k, _: ppo.train_step(h, s, k), iters, over_runs=False)

  @jax.jit
  def chunk_fn(state, key):
    key, k = jax.random.split(key)
    state, metrics = chunk(hp, state, k, None)
    return state, key, metrics

  @jax.jit
  def eval_episodes(policy_params, obs_stats, key):
    policy = evaluation.gaussian_policy_fn(ppo.actor_critic, policy_params, obs_stats,
                                           obs_clip=config.obs_clip)  # as it trained
    out = evaluation.evaluate(raw_env, policy, key, args.eval_episodes, spec.episode_length)
    return out.returns, jax.numpy.sum(out.nonfinite)

  eval_time = loop.Longest()  # the final evaluation, after the loop, may take as long

  def eval_returns(policy_params, obs_stats, key):
    """Returns float32 [episodes] and how many met a non-finite step, on the host."""
    returns, bad = eval_time(lambda: jax.device_get(eval_episodes(policy_params, obs_stats,
                                                                  key)))
    return np.asarray(returns), int(bad)

  chunk_steps = iters * config.steps_per_iteration
  evaluate = Kept(eval_returns, chunk_steps)

  key = jax.random.PRNGKey(args.seed)
  key, k_init = jax.random.split(key)
  state = jax.jit(ppo.init, static_argnums=1)(k_init, spec.observation_size)
  diverged = None
  try:
    state, key, done = runner.train_chunks(
        run, chunk_fn, state, key, resume_command, num_chunks=args.chunks,
        env_steps_per_chunk=chunk_steps, evaluate=evaluate,
        max_seconds=args.max_seconds, started=began, desc=f"expert {args.env}",
        postfix_key="eval/return_mean", task=args.env, reserve=lambda: eval_time.seconds,
        setup_from=cli.setup_start(began))
  except rundir.TrainingDiverged as e:
    if evaluate.last is None:
      raise
    diverged = e
    done = evaluate.last["chunk"]

  chosen = (getattr(evaluate, args.keep) if evaluate.last is not None
            else _candidate(state, done, chunk_steps, {"eval/return_mean": None}))
  if chosen is None:  # every chunk's evaluation was NaN or inf
    raise rundir.RunError(f"{run.path}: no chunk's evaluation was finite, so --keep best "
                          "has none to keep; no expert written (try --keep last)")
  returns, bad = eval_returns(chosen["policy"], chosen["obs_stats"],
                              jax.random.PRNGKey(20_000))  # fresh episodes
  history = rundir.read_metrics(run.path)
  info = {"env_steps": chosen["env_steps"], "chunks": done, "keep": args.keep,
          "selected_chunk": chosen["chunk"], "selected_chunk_eval": chosen["chunk_eval"],
          "solver": args.solver, "solver_settings": _settings_dict(args.env, args.solver),
          "eval_return_mean": _finite(returns.mean()), "eval_return_std": _finite(returns.std()),
          "eval_episodes": args.eval_episodes, "eval_nonfinite_episodes": bad,
          "nonfinite_resets": int(sum(history.get(nonfinite.METRIC, []))),
          "plateau": rundir.plateaued(history.get("eval/return_mean", []), 0.05),
          "commit": commit, "device": cli.device_description(),
          "command": " ".join(sys.argv)}
  if diverged is not None:
    info["diverged"] = str(diverged)
  experts.save(run.path / "expert", args.env, config, chosen["policy"],
               chosen["obs_stats"], info)
  run.write_json("eval.json", info)
  if args.save_expert is not None:
    if args.save_expert.exists():
      shutil.rmtree(args.save_expert)
    shutil.copytree(run.path / "expert", args.save_expert)
  print(f"{args.env}: return {returns.mean():.1f} +- {returns.std():.1f}"
        f" ({args.keep} chunk {chosen['chunk']} of {done}, {info['env_steps']:.3g} steps);"
        f" run in {run.path}")
  if diverged is not None:
    raise diverged
  interrupts.raise_if_requested()


KEEP = ("best", "last")
ADVANTAGES = ("iteration", "epoch", "minibatch")


@dataclasses.dataclass
class Kept:
  """The host loop's ``evaluate`` of an expert run, and the policies ``--keep`` chooses
  from: the last chunk's and the best-scored one's (``_candidate``'s host copies; ``best``
  None while no chunk has scored a finite return, both None before any chunk ran)."""

  returns: Callable  # (policy params, obs stats, key) -> (returns [episodes], non-finite)
  chunk_steps: int
  last: dict | None = None
  best: dict | None = None

  def __call__(self, state, chunk_index: int) -> dict:
    returns, _ = self.returns(state.params["policy"], state.obs_stats,
                              jax.random.PRNGKey(10_000 + chunk_index))
    row = {"eval/return_mean": float(returns.mean()), "eval/return_std": float(returns.std())}
    self.last = _candidate(state, chunk_index + 1, self.chunk_steps, row)
    self.best = better(self.best, self.last)
    return row


def _candidate(state, chunk: int, chunk_steps: int, row: dict) -> dict:
  """A chunk's policy and normaliser on the host (small: kept for every chunk in turn);
  ``chunk_eval`` None where its evaluation is not finite (or there was none)."""
  return {"chunk": chunk, "env_steps": float(chunk * chunk_steps),
          "chunk_eval": _finite(row["eval/return_mean"]),
          "policy": jax.device_get(state.params["policy"]),
          "obs_stats": jax.device_get(state.obs_stats)}


def _finite(x) -> float | None:
  """``x`` as a float, None where it is NaN or inf (or None): expert.json holds no NaN."""
  return float(x) if x is not None and math.isfinite(x) else None


def better(best: dict | None, candidate: dict) -> dict | None:
  """The ``--keep best`` choice after ``candidate``'s evaluation: it, where its score is
  finite and above ``best``'s (or there is no ``best``); else ``best``, which is None while
  no chunk has scored a finite return."""
  if candidate["chunk_eval"] is None:
    return best
  return candidate if best is None or candidate["chunk_eval"] > best["chunk_eval"] else best
