"""MJX Ant at 4096 envs: raw rollout steps/s, our PPO's training steps/s and return,
and brax's PPO at the same batch shape and step budget, in one run on one device.

Both PPOs' steps/s are timed over the same span, from the end of the first chunk's
evaluation (so compilation is out) to the end of the last: chunks 2..N with their
evaluations, which brax's trainer runs inside its loop. Wall time is the whole run.

brax 0.14's trainer calls ``jax.device_put_replicated`` (removed in jax 0.11);
``common.shim_device_put_replicated`` restores it for one device, as the GPU machine's notes
describe.

  python benchmarks/ppo_throughput.py                      # GPU, 30M steps each
  python benchmarks/ppo_throughput.py --num-envs 8 --total-steps 2000 --skip-brax  # CPU smoke
"""

from __future__ import annotations

import dataclasses
import sys
import time

import jax
import numpy as np
import tyro

import common

from cgail_jax import envs, evaluation
from cgail_jax import recipes
from cgail_jax.ppo import PPO, PPOConfig
from cgail_jax.step import iterations_per_chunk, scan_steps


@dataclasses.dataclass
class Args:
  task: str = "ant"
  num_envs: int = 4096
  total_steps: int = 30_000_000
  chunks: int = 5
  raw_steps: int = 500
  eval_episodes: int = 128
  variants: tuple[str, ...] = ("vector", "softplus+epoch-gae")
  """Our PPO variants, each a row: STD (vector or softplus, see cgail_jax/networks.py),
  then any of the options in VARIANT_OPTIONS: +tanh (tanh-squashed actions, brax's;
  default: clipped), +epoch-gae or +mb-gae (advantages recomputed before every epoch, or
  for every minibatch as brax does; default: once per iteration), +trunc-mask (brax's
  time-limit handling; default: bootstrap), +adam-eps8 (Adam eps 1e-8, brax's; default
  1e-5), +lookahead (brax's policy advantages; default: GAE), +init1 (the policy's output
  layer initialised LeCun uniform, brax's; default: scale 0.01), +no-obs-clip (normalised
  observations not clipped, brax's; default: clipped to [-10, 10]), e.g.
  softplus+tanh+epoch-gae."""
  skip_brax: bool = False
  seed: int = 0
  """Ours: init key seed, training key seed + 1; brax's trainer: seed + 1 (0: the keys of
  every earlier result file)."""
  save: bool = True


def raw_rollout(task: str, num_envs: int, steps: int) -> tuple[float, float]:
  env = envs.wrap_for_training(envs.make(task))

  def run(key):
    state = env.reset(jax.random.split(key, num_envs))
    def step(state, k):
      a = jax.random.uniform(k, (num_envs, env.action_size), minval=-1.0, maxval=1.0)
      return env.step(state, a), ()
    state, _ = jax.lax.scan(step, state, jax.random.split(key, steps))
    return state.obs
  key = jax.random.PRNGKey(0)
  compiled, compile_s = common.compile_timed(run, key)
  _, seconds = common.timed(compiled, key)
  return num_envs * steps / seconds, compile_s


VARIANT_OPTIONS = {
    "epoch-gae": {"advantages_per_epoch": True},
    "mb-gae": {"advantages_per_minibatch": True},
    "tanh": {"action_squash": "tanh"},
    "trunc-mask": {"truncation": "mask"},
    "adam-eps8": {"adam_eps": 1e-8},
    "lookahead": {"advantage_estimator": "lookahead"},
    "init1": {"policy_out_scale": 1.0},
    "no-obs-clip": {"obs_clip": None},
}
# What a variant does not name is PPOConfig's default, not the task recipe's.
VARIANT_DEFAULTS = {name: getattr(PPOConfig(), name)
                    for option in VARIANT_OPTIONS.values() for name in option}


def variant_config(config, variant: str):
  """``config`` with a variant's settings: ``STD[+OPTION...]``, OPTION in VARIANT_OPTIONS."""
  std, *options = variant.split("+")
  changes = dict(VARIANT_DEFAULTS, policy_std=std)
  for option in options:
    if option not in VARIANT_OPTIONS:
      raise SystemExit(f"--variants: {variant!r}: unknown option {option!r} "
                       f"(valid: {', '.join(VARIANT_OPTIONS)})")
    changes.update(VARIANT_OPTIONS[option])
  config = dataclasses.replace(config, **changes)
  try:
    config.validate()
  except ValueError as e:
    raise SystemExit(f"--variants: {variant!r}: {e}")
  return config


def ours(args: Args, variant: str) -> dict:
  recipe = recipes.EXPERT[args.task]
  config = variant_config(dataclasses.replace(recipe.config, num_envs=args.num_envs), variant)
  raw_env = envs.make(args.task)
  ppo = PPO.create(config, envs.wrap_for_training(raw_env), raw_env.action_size)
  hp = recipe.hparams.as_arrays()
  iters = iterations_per_chunk(args.total_steps, config.steps_per_iteration, args.chunks)
  chunk = jax.jit(scan_steps(ppo.train_step, iters))
  eval_fn = jax.jit(lambda s, k: evaluation.evaluate(
      raw_env, evaluation.gaussian_policy_fn(ppo.actor_critic, s.params["policy"],
                                             s.obs_stats, obs_clip=config.obs_clip),
      k, args.eval_episodes)[0])
  start = time.perf_counter()
  state = jax.jit(ppo.init, static_argnums=1)(jax.random.PRNGKey(args.seed),
                                                    envs.task_spec(args.task).observation_size)
  key = jax.random.PRNGKey(args.seed + 1)
  train_s, curve, ends, spread = 0.0, [], [], []
  for c in range(args.chunks):
    key, k = jax.random.split(key)
    t0 = time.perf_counter()
    state, _ = jax.block_until_ready(chunk(hp, state, k))
    if c > 0:
      train_s += time.perf_counter() - t0
    returns = np.asarray(eval_fn(state, jax.random.PRNGKey(100 + c)))
    ends.append(time.perf_counter())  # the chunk and its evaluation done
    curve.append((float(state.env_steps), float(returns.mean())))
    spread.append(float(returns.std()))
    print(f"ours ({variant}): {curve[-1][0]:.3g} steps, return {curve[-1][1]:.1f}", flush=True)
  steps_after_first = (args.chunks - 1) * iters * config.steps_per_iteration
  return {"steps": float(state.env_steps), "wall_s": time.perf_counter() - start,
          "first_chunk_s": ends[0] - start,
          "steps_per_s": steady_rate(curve, ends),
          "train_only_steps_per_s": steps_after_first / train_s if train_s else float("nan"),
          "final_return": curve[-1][1], "final_return_std": spread[-1], "curve": curve,
          "batch": f"{config.num_envs} envs x {config.unroll_length} x {config.num_unrolls}"}


def steady_rate(curve, ends) -> float:
  """Env steps per second from the end of the first chunk's evaluation to the end of the
  last one: chunks 2..N with their evaluations, the same span for ours and brax's (brax's
  trainer evaluates inside its loop, so its chunks cannot be timed without them)."""
  if len(curve) < 2:
    return float("nan")
  return (curve[-1][0] - curve[0][0]) / (ends[-1] - ends[0])


def brax_ppo(args: Args) -> dict:
  common.shim_device_put_replicated()
  from brax import envs as brax_envs
  from brax.training.agents.ppo import train as brax_train
  env = brax_envs.get_environment(args.task, backend="mjx")
  # brax's update batch is batch_size x num_minibatches sequences of unroll_length; ours is
  # num_envs x num_unrolls: the same number of env steps per update at any --num-envs.
  ours_cfg = recipes.EXPERT[args.task].config
  batch_size = args.num_envs * ours_cfg.num_unrolls // ours_cfg.num_minibatches
  times, curve, spread = [time.perf_counter()], [], []

  def progress(step, metrics):
    times.append(time.perf_counter())
    curve.append((float(step), float(metrics["eval/episode_reward"])))
    spread.append(float(metrics.get("eval/episode_reward_std", float("nan"))))
    print(f"brax: {step:.3g} steps, return {curve[-1][1]:.1f}", flush=True)

  brax_train.train(environment=env, num_timesteps=args.total_steps, num_evals=args.chunks + 1,
                   reward_scaling=10, episode_length=1000, normalize_observations=True,
                   action_repeat=1, unroll_length=5, num_minibatches=32,
                   num_updates_per_batch=4, discounting=0.97, learning_rate=3e-4,
                   entropy_cost=1e-2, num_envs=args.num_envs, batch_size=batch_size,
                   seed=args.seed + 1, deterministic_eval=True, progress_fn=progress)
  # curve[0] is brax's evaluation before training; curve[1] ends its first training chunk
  # (compilation included), as ours' first.
  return {"steps": curve[-1][0], "wall_s": times[-1] - times[0],
          "first_chunk_s": times[2] - times[0],
          "steps_per_s": steady_rate(curve[1:], times[2:]),
          "final_return": curve[-1][1], "final_return_std": spread[-1], "curve": curve}


def main(args: Args) -> None:
  recipe = recipes.EXPERT[args.task].config
  for variant in args.variants:  # refuse a bad variant before anything runs
    variant_config(recipe, variant)
  raw_sps, raw_compile = raw_rollout(args.task, args.num_envs, args.raw_steps)
  print(f"raw: {raw_sps:,.0f} steps/s (compile {raw_compile:.0f} s)", flush=True)
  result = {"raw": {"steps_per_s": raw_sps, "compile_s": raw_compile}}
  for variant in args.variants:
    result[f"ours-{variant}"] = ours(args, variant)
  if not args.skip_brax:
    result["brax"] = brax_ppo(args)
  rows = [["raw rollout (random actions)", f"{raw_sps:,.0f}", "1.00x", "", "", ""]]
  names = [f"ours-{v}" for v in args.variants] + ["brax"]
  for name in names:
    if name in result:
      r = result[name]
      label = f"ours PPO ({name[5:]})" if name.startswith("ours-") else "brax PPO"
      rows.append([label, f"{r['steps_per_s']:,.0f}",
                   f"{r['steps_per_s'] / raw_sps:.2f}x", f"{r['steps']:.3g}",
                   f"{r['wall_s']:.0f}",
                   f"{r['final_return']:.0f} ± {r['final_return_std']:.0f}"])
  table = common.markdown_table(
      ["what", "env steps/s (chunks 2-N, evaluations included)", "vs raw", "steps",
       "wall s (all of it)", "return (mean ± std over the episodes)"],
      rows)
  if "brax" in result:
    table += "\n"
    for variant in args.variants:
      ours_r, brax_r = result[f"ours-{variant}"], result["brax"]
      table += (f"\nours ({variant}) / brax: steps/s "
                f"{ours_r['steps_per_s'] / brax_r['steps_per_s']:.2f}x, wall "
                f"{brax_r['wall_s'] / ours_r['wall_s']:.2f}x, final return "
                f"{ours_r['final_return']:.0f} vs {brax_r['final_return']:.0f}")
  print(table)
  if args.save:
    path = common.save_results(f"ppo_throughput_{args.task}", f"PPO throughput on MJX {args.task}",
                               table + "\n", result, "python " + " ".join(sys.argv))
    print(f"saved {path}")


if __name__ == "__main__":
  main(tyro.cli(Args))
