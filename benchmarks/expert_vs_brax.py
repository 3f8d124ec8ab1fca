"""A shipped expert against brax's own PPO on the same task, batch shape and step budget.

For ``--task T`` it reads ``data/experts/T/expert.json``, rebuilds the PPO sizes and scalars
its run used (its recorded ``train_expert.py`` command, parsed by that script's own ``Args``
and ``build`` in ``cgail_jax.host.expert_run``: the recipe with the command's overrides), then

1. trains brax 0.14's PPO (``brax.training.agents.ppo.train``) on this project's task env
   (``cgail_jax.envs.make(T)`` with the solver settings the expert trained under) at the
   expert's ``num_envs``, with the recipe's learning rate, entropy cost, discount, reward
   scaling, clip, GAE lambda, value cost, unroll length, minibatches and networks, epochs as
   ``num_updates_per_batch`` and ``batch_size`` set so that one update takes as many env
   steps as ours, for the steps of the expert's whole run, evaluated (deterministic, as
   brax's ``deterministic_eval``) after every chunk of that run;
2. re-evaluates the shipped expert with deterministic actions on fresh episodes, as many
   as brax's evaluation runs;
3. evaluates brax's final policy the same way, on the same episodes, to check that brax's
   evaluator and ours measure the same thing;
4. writes the table (``expert_vs_brax_table``) with ``common.save_results`` as
   ``expert_vs_brax_<task>``.

brax's own choices (tanh-squashed Gaussian with a scalar std, per-minibatch advantages,
truncation handling, Adam eps, initialisation) are kept: it is brax's PPO, not ours.

  python benchmarks/expert_vs_brax.py --task hopper
  python benchmarks/expert_vs_brax.py --task pointmass --total-steps 2560 --evals 2 \
      --eval-episodes 4 --no-save                                   # CPU smoke, seconds
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import shlex
import sys
import time
from pathlib import Path

import jax
import numpy as np
import tyro

import common  # benchmarks/common.py, beside this script
from expert_vs_brax_table import cpu_cores, steps_per_update, table

from cgail_jax import checkpoint, envs, evaluation
from cgail_jax.data import experts
from cgail_jax.host import cli
from cgail_jax.host import expert_run as train_expert  # experiments/train_expert.py's Args, build


@dataclasses.dataclass
class Args:
  task: str = "hopper"
  """A task with a shipped expert (data/experts/<task>/expert.json)."""
  expert_dir: Path | None = None
  """The expert's directory (default data/experts/<task>)."""
  total_steps: int | None = None
  """brax's env steps (default: the expert's whole run, every chunk it trained)."""
  evals: int | None = None
  """brax's evaluations after training starts, evenly spaced (default: the expert run's
  chunks in --total-steps, so they fall where its chunks ended); brax also evaluates at
  step 0."""
  eval_episodes: int = 64
  """Episodes of each brax evaluation (brax's num_eval_envs) and of the expert's
  re-evaluation."""
  seed: int = 0
  """brax's trainer seed; the expert's re-evaluation uses key 30_000 + seed."""
  save: bool = True


@dataclasses.dataclass(frozen=True)
class ExpertRun:
  """What a shipped expert's training run was, read back from its expert.json."""

  task: str
  directory: Path
  info: dict            # expert.json
  config: object        # PPOConfig of the run
  hparams: object       # PPOHParams of the run
  chunk_steps: int      # env steps per chunk
  chunks: int           # chunks the run trained
  selected_steps: int   # env steps of the chunk that became the expert

  @property
  def total_steps(self) -> int:
    return self.chunks * self.chunk_steps

  @property
  def solver_settings(self):
    return experts.recorded_solver_settings(self.info)


def expert_run(task: str, directory: Path | None = None) -> ExpertRun:
  """Parses ``directory/expert.json`` (default ``data/experts/<task>``); raises a user error
  (UnknownTaskError, FileNotFoundError, CheckpointError) naming what is wrong."""
  envs.task_spec(task)
  directory = Path(directory) if directory is not None else experts.default_dir(task)
  path = directory / experts.EXPERT_JSON
  if not path.is_file():
    raise FileNotFoundError(f"no expert for task {task!r}: {path} does not exist (train one "
                            f"with experiments/train_expert.py --env {task} --save-expert "
                            f"{directory})")
  info = checkpoint.read_json(path)
  if info.get("task") != task:
    raise checkpoint.CheckpointError(f"{path}: expert is for task {info.get('task')!r}, "
                                     f"not {task!r}")
  argv = shlex.split(info.get("command", ""))[1:]
  try:
    args = tyro.cli(train_expert.Args, args=argv, console_outputs=False)
  except SystemExit:
    raise checkpoint.CheckpointError(f"{path}: its command {info.get('command')!r} is not "
                                     "one train_expert.py parses") from None
  if args.resume is not None or args.env != task:
    raise checkpoint.CheckpointError(f"{path}: its command is a --resume or another task's; "
                                     "the run's sizes cannot be read from it")
  config, hparams, iters = train_expert.build(args)
  recorded = {"policy_hidden": list(config.policy_hidden), "activation": config.activation,
              "policy_std": config.policy_std, "action_squash": config.action_squash}
  defaults = {"policy_std": "vector", "action_squash": "clip"}  # absent from older files
  for name, value in recorded.items():
    if info.get(name, defaults.get(name)) != value:
      raise checkpoint.CheckpointError(
          f"{path}: {name} is {info.get(name)!r}, but its command with today's recipe gives "
          f"{value!r}: the recipe changed since the expert was trained")
  chunk_steps = iters * config.steps_per_iteration
  selected = int(info["env_steps"])
  if selected % chunk_steps or not 0 < selected <= info["chunks"] * chunk_steps:
    raise checkpoint.CheckpointError(f"{path}: env_steps {selected} is not a chunk end of a "
                                     f"run of {info['chunks']} chunks of {chunk_steps} steps")
  return ExpertRun(task, directory, info, config, hparams, chunk_steps, int(info["chunks"]),
                   selected)


def brax_settings(run: ExpertRun) -> dict:
  """brax ``ppo.train`` keyword arguments (JSON-able) for the run's sizes and scalars.

  brax's update batch is ``batch_size * num_minibatches`` sequences of ``unroll_length``
  steps; ours is ``num_unrolls * num_envs`` of them, so both take the same env steps per
  update, split into the same number of minibatches."""
  config, hp = run.config, run.hparams
  max_grad_norm = float(hp.max_grad_norm)
  return {
      "num_envs": config.num_envs, "unroll_length": config.unroll_length,
      "batch_size": config.num_envs * config.num_unrolls // config.num_minibatches,
      "num_minibatches": config.num_minibatches, "num_updates_per_batch": config.num_epochs,
      "learning_rate": float(hp.learning_rate), "entropy_cost": float(hp.entropy_cost),
      "discounting": float(hp.discount), "reward_scaling": float(hp.reward_scale),
      "clipping_epsilon": float(hp.clip_eps), "gae_lambda": float(hp.gae_lambda),
      "vf_loss_coefficient": float(hp.value_cost),
      "max_grad_norm": None if math.isinf(max_grad_norm) else max_grad_norm,
      "normalize_observations": config.normalize_observations,
      "normalize_advantage": config.normalize_advantages,
      "episode_length": envs.EPISODE_LENGTH, "action_repeat": 1,
      "policy_hidden": list(config.policy_hidden), "value_hidden": list(config.value_hidden),
      "activation": config.activation,
  }


def eval_steps(settings: dict, total_steps: int, evals: int) -> list[int]:
  """The env steps at which brax's ``train`` evaluates (its own arithmetic): 0, then after
  each of ``evals`` epochs of ceil(total / (evals * steps per update)) updates."""
  per_epoch = math.ceil(total_steps / (evals * steps_per_update(settings)))
  return [i * per_epoch * steps_per_update(settings) for i in range(evals + 1)]


def train_brax(env, settings: dict, total_steps: int, evals: int, eval_episodes: int,
               seed: int):
  """Runs brax's PPO on ``env`` (an unbatched brax Env). Returns its evaluations
  ``curve`` [(steps, mean, std, mean episode length)] with ``wall_s`` (the whole call,
  compilation and evaluations included) and brax's own ``train_s`` and ``eval_s``, and its
  final policy as a deterministic ``evaluation.PolicyFn``."""
  common.shim_device_put_replicated()
  from brax.training.agents.ppo import networks as brax_networks
  from brax.training.agents.ppo import train as brax_train
  import flax.linen as nn
  kwargs = dict(settings)
  factory = functools.partial(
      brax_networks.make_ppo_networks,
      policy_hidden_layer_sizes=tuple(kwargs.pop("policy_hidden")),
      value_hidden_layer_sizes=tuple(kwargs.pop("value_hidden")),
      activation=getattr(nn, kwargs.pop("activation")))
  curve, last = [], {}

  def progress(step, metrics):
    last.update(metrics)
    curve.append((int(step), float(metrics["eval/episode_reward"]),
                  float(metrics["eval/episode_reward_std"]),
                  float(metrics["eval/avg_episode_length"])))
    print(f"brax: {step:,} steps, return {curve[-1][1]:.1f} ± {curve[-1][2]:.1f}", flush=True)

  start = time.perf_counter()
  make_policy, params, _ = brax_train.train(
      environment=env, num_timesteps=total_steps, num_evals=evals + 1,
      num_eval_envs=eval_episodes, deterministic_eval=True, seed=seed,
      network_factory=factory, progress_fn=progress, **kwargs)
  result = {"curve": curve, "wall_s": time.perf_counter() - start,
            "train_s": float(last.get("training/walltime", math.nan)),
            "eval_s": float(last.get("eval/walltime", math.nan))}
  inference = make_policy(params, deterministic=True)
  return result, lambda obs, key: inference(obs, key)[0]


def evaluate_policy(policy_fn, env, episodes: int, seed: int) -> dict:
  """Deterministic returns of ``policy_fn`` on ``episodes`` episodes of ``env``, from the
  starts of key 30_000 + ``seed``: the same episodes for every policy."""
  fn = jax.jit(lambda key: evaluation.evaluate(env, policy_fn, key, episodes))
  start = time.perf_counter()
  returns, lengths, _ = jax.block_until_ready(fn(jax.random.PRNGKey(30_000 + seed)))
  returns, lengths = np.asarray(returns), np.asarray(lengths)
  return {"mean": float(returns.mean()), "std": float(returns.std()),
          "mean_length": float(lengths.mean()), "episodes": episodes,
          "wall_s": time.perf_counter() - start}


def check(args: Args) -> ExpertRun:
  """Every error a user can cause, before anything compiles."""
  run = expert_run(args.task, args.expert_dir)
  for name in ("total_steps", "evals"):
    value = getattr(args, name)
    if value is not None and value < 1:
      raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {value}")
  if args.eval_episodes < 1:
    raise ValueError(f"--eval-episodes must be >= 1, got {args.eval_episodes}")
  if args.seed < 0:
    raise ValueError(f"--seed must be >= 0, got {args.seed}")
  return run


def summarize(run: ExpertRun, curve: list, expert_eval: dict) -> dict:
  """brax's best evaluation, its evaluation nearest the expert's selected steps and its
  last, against the expert's re-evaluation. A brax run stopped short of the expert's
  selected steps (``--total-steps`` below them) has no evaluation at that step count: its
  entries are None, and its best is only brax at a smaller budget."""
  trained = [p for p in curve if p[0] > 0] or curve
  best = max(trained, key=lambda p: p[1])
  point = lambda p: {"steps": p[0], "mean": p[1], "std": p[2], "mean_length": p[3]}
  at_expert = None
  if curve[-1][0] >= run.selected_steps:
    at_expert = min(curve, key=lambda p: (abs(p[0] - run.selected_steps), -p[0]))
  return {"brax_best": point(best),
          "brax_at_expert_steps": None if at_expert is None else point(at_expert),
          "brax_last": point(curve[-1]), "expert": expert_eval,
          "expert_minus_brax_best": expert_eval["mean"] - best[1],
          "expert_minus_brax_at_expert_steps":
              None if at_expert is None else expert_eval["mean"] - at_expert[1]}


def main(args: Args) -> None:
  run = check(args)
  settings = brax_settings(run)
  total = args.total_steps or run.total_steps
  evals = args.evals or max(1, total // run.chunk_steps)
  env = envs.make(args.task, run.solver_settings)
  expert = experts.load(args.task, run.directory)
  print(f"{args.task}: expert at {run.selected_steps:,} of a {run.total_steps:,}-step run; "
        f"brax evaluates at {eval_steps(settings, total, evals)}", flush=True)
  expert_eval = evaluate_policy(expert.policy_fn(True), env, args.eval_episodes, args.seed)
  print(f"expert: return {expert_eval['mean']:.1f} ± {expert_eval['std']:.1f}", flush=True)
  brax, brax_policy = train_brax(env, settings, total, evals, args.eval_episodes, args.seed)
  brax["last_policy_here"] = evaluate_policy(brax_policy, env, args.eval_episodes, args.seed)
  summary = summarize(run, brax["curve"], expert_eval)
  text = table(run, brax["curve"], summary, brax, settings, args.eval_episodes, args.seed)
  print(text)
  if args.save:
    import brax as brax_package
    data = {"task": args.task, "commit": cli.git_commit(),
            "brax_version": brax_package.__version__, "cpu_cores": cpu_cores(),
            "xla_flags": os.environ.get("XLA_FLAGS", ""),
            "brax_settings": settings, "total_steps": total, "evals": evals,
            "eval_episodes": args.eval_episodes, "seed": args.seed,
            "expert": {"directory": str(run.directory), "command": run.info["command"],
                       "commit": run.info.get("commit"), "chunk_steps": run.chunk_steps,
                       "chunks": run.chunks, "selected_steps": run.selected_steps},
            "brax": brax, **summary}
    path = common.save_results(f"expert_vs_brax_{args.task}",
                               f"Shipped {args.task} expert vs brax's PPO, same env and budget",
                               text, data,
                               "python " + " ".join(sys.argv))
    print(f"saved {path}")


if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: main(tyro.cli(Args))))
