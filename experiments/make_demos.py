"""Rolls out a task's shipped expert and saves demonstrations with their sidecar.

  python experiments/make_demos.py --env hopper            # data/demos/hopper.npz + .json
  python experiments/make_demos.py --env hopper --episodes 64 --force
  python experiments/make_demos.py --env walker2d --solver tuned --force  # today's solver
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import jax
import numpy as np

from cgail_jax import envs, evaluation
from cgail_jax.data import demos, experts
from cgail_jax.host import cli, compile_cache


@dataclasses.dataclass
class Args:
  env: str = "hopper"
  """Task whose expert (data/experts/<env>/ unless --expert-dir) is rolled out: a built-in
  one, playground:<Name> or module:factory (their files: data/experts/<name with ":" as
  "__">)."""
  episodes: int = 32
  """Expert episodes of up to the task's time limit (1000 steps unless it says otherwise).
  Only whole ones are kept: an episode that meets a non-finite step (NaN or inf) is dropped
  and more are rolled out, up to 4x this many."""
  random_episodes: int = 64
  """Episodes of the uniform random policy: the 0 of the normalised score (>= 50); whole
  ones only, as the expert's."""
  stochastic: bool = False
  """Sample the expert's Gaussian instead of taking its mean action."""
  expert_dir: Path | None = None
  out: Path | None = None
  """Demo file (default data/demos/<env>.npz, ":" as "__"); its sidecar is the same name
  with .json."""
  solver: str = "recorded"
  """MJX solver settings the expert is rolled out under: recorded (the ones it trained
  under, from its expert.json), tuned (the tasks' current ones) or brax."""
  seed: int = 0
  force: bool = False
  """Replace existing demo files."""
  compile_cache: compile_cache.Flag = True


def episodes_from_rollout(out: dict) -> demos.Trajectories:
  """Crops each parallel episode at its length (termination or time limit)."""
  host = jax.device_get(out)
  obs, acts, rews, terminal = [], [], [], []
  for i, length in enumerate(host["length"]):
    obs.append(host["obs"][i, :length + 1])
    acts.append(host["action"][i, :length])
    rews.append(host["reward"][i, :length])
    terminal.append(bool(host["terminated"][i]))
  return demos.Trajectories.from_episodes(obs, acts, rews, terminal)


ROLLOUT_FACTOR = 4  # episodes rolled out at most, per episode asked for


def whole_finite(roll, key, wanted: int) -> tuple[dict, int]:
  """Episodes that met no non-finite step (``envs.nonfinite``), at most ``wanted``:
  ``roll(key)`` -> host arrays [E, ...] with ``nonfinite`` bool [E], on ``key``, then on
  ``fold_in(key, n)`` (n: episodes rolled so far) until ``wanted`` are in hand or
  ``ROLLOUT_FACTOR * wanted`` were rolled. Returns (their arrays, how many were dropped)."""
  parts, rolled, kept = [], 0, 0
  while kept < wanted and rolled < ROLLOUT_FACTOR * wanted:
    out = jax.device_get(roll(key if rolled == 0 else jax.random.fold_in(key, rolled)))
    finite = ~np.asarray(out["nonfinite"])
    parts.append({k: np.asarray(v)[finite] for k, v in out.items()})
    rolled, kept = rolled + len(finite), kept + int(finite.sum())
  return {k: np.concatenate([p[k] for p in parts])[:wanted] for k in parts[0]}, rolled - kept


def _check_enough(task: str, what: str, flag: str, got: dict, wanted: int, dropped: int):
  """A ValueError (one line, exit 2) when fewer than ``wanted`` whole episodes are in hand."""
  have = len(got["nonfinite"])
  if have < wanted:
    raise ValueError(f"{task}: only {have} of {have + dropped} {what} episodes met no "
                     f"non-finite step (NaN or inf), {flag} asks for {wanted}; no demo file "
                     "written")


def _finite_or_none(x):
  """A number of an expert.json as it may go into a sidecar (no NaN): NaN and inf as None."""
  return None if isinstance(x, float) and not math.isfinite(x) else x


def main(args: Args) -> None:
  spec = envs.task_spec(args.env)
  if args.episodes < 1:
    raise ValueError("--episodes must be >= 1")
  if args.random_episodes < demos.MIN_RANDOM_EPISODES:
    raise ValueError(f"--random-episodes must be >= {demos.MIN_RANDOM_EPISODES}")
  out = args.out or demos.demo_path(args.env)
  for path in (Path(out), demos.sidecar_path(out)):
    if path.exists() and not args.force:
      raise FileExistsError(f"{path}: exists (pass --force to replace it)")
  if args.solver not in ("recorded", "tuned", "brax"):
    raise ValueError(f"--solver must be recorded, tuned or brax, got {args.solver!r}")
  expert = experts.load(args.env, args.expert_dir)
  settings = expert.solver_settings if args.solver == "recorded" else args.solver
  resolved = envs.solver_lib.resolve(args.env, settings)
  recorded = resolved.as_dict() if resolved is not None else None
  env = envs.make(args.env, settings)
  key_expert, key_random = jax.random.split(jax.random.PRNGKey(args.seed))
  rollout = jax.jit(lambda k: evaluation.rollout_episodes(
      env, expert.policy_fn(deterministic=not args.stochastic), k, args.episodes,
      spec.episode_length))
  expert_out, expert_dropped = whole_finite(rollout, key_expert, args.episodes)
  _check_enough(args.env, "expert", "--episodes", expert_out, args.episodes, expert_dropped)
  trajectories = episodes_from_rollout(expert_out)
  random_rollout = jax.jit(lambda k: evaluation.evaluate(
      env, evaluation.random_policy_fn(env.action_size), k, args.random_episodes,
      spec.episode_length)._asdict())
  random_out, random_dropped = whole_finite(random_rollout, key_random, args.random_episodes)
  _check_enough(args.env, "random", "--random-episodes", random_out, args.random_episodes,
                random_dropped)
  if expert_dropped or random_dropped:
    print(f"{args.env}: dropped {expert_dropped} expert and {random_dropped} random episodes "
          "that met a non-finite step (NaN or inf), and rolled out more in their place",
          file=sys.stderr)
  meta = {
      "task": args.env, "solver": recorded or {},
      "random_returns": random_out["returns"].tolist(),
      "expert_policy": "stochastic" if args.stochastic else "deterministic (mean action)",
      "expert_info": {k: _finite_or_none(expert.info.get(k)) for k in
                      ("env_steps", "eval_return_mean", "eval_return_std", "device", "commit")},
      "nonfinite_episodes_dropped": {"expert": expert_dropped, "random": random_dropped},
      "git_commit": cli.git_commit(), "command": "python " + " ".join(sys.argv),
  }
  sidecar = demos.save(out, trajectories, meta, overwrite=args.force)
  print(f"{args.env}: {sidecar['num_trajectories']} episodes, expert return "
        f"{sidecar['expert_return_mean']:.1f} +- {sidecar['expert_return_std']:.1f}, random "
        f"{sidecar['random_return_mean']:.1f} +- {sidecar['random_return_std']:.1f} -> {out}")


if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: main(cli.parse(Args))))
