"""What ``experiments/run.py`` runs: any algorithm, a vmapped grid of (k, alpha, seed)
runs, through the shared host loop, run directory, evaluation and checkpoints.

Each algorithm is reduced to an ``Algorithm``: ``init(key, expert)``, a pure
``step(hparams, state, key, expert)``, the policy it evaluates, and its traced
hyper-parameters for a given k and alpha. The runner stacks one hyper-parameter set and one
key per run (k x alpha x seeds) and ``jax.vmap``s init, the chunk of steps and the
evaluation over them, so the whole grid is one XLA program; run (k_i, seed_j) is the same
computation as the solo run with that k and seed. alpha (the generator's controller,
``generator_control``) joins the grid only when some value is not 0.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from pathlib import Path
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from cgail_jax import (cli, demos, envs, evaluation, experts, loop, networks, runs, scores,
                       sharding)
from cgail_jax import generator_control as gc
from cgail_jax.adversarial import Adversarial, AdversarialConfig, AdversarialHParams
from cgail_jax.baselines import (BC, BCConfig, BCHParams, DAgger, DAggerConfig,
                                 DAggerHParams, warm_start)
from cgail_jax.config import RunConfig
from cgail_jax.ppo import PPO, PPOConfig, scan_steps

# A rough CPU rate of MJX training, for the start-up estimate only (this 2-core machine).
CPU_STEPS_PER_S = 1_000
# Environment steps per adversarial run, as in imitation's benchmark runs (1e7).
IMITATION_STEPS = {"pointmass": 400_000}
DEFAULT_IMITATION_STEPS = 10_000_000
SMOKE_PPO = dict(num_envs=8, unroll_length=5, num_unrolls=2, num_minibatches=2, num_epochs=1)
DENSITY_STEPS, SMOKE_DENSITY_STEPS = 10_000, 100  # BC steps fitting u2's expert density
# Training scalars that metrics.csv (and TensorBoard) also keep per run, "name[k=..,seed=..]",
# beside their mean over the runs: what each run's discriminator and policy did between two
# evaluations, so one seed's rise and fall can be read against its D.
PER_RUN_METRICS = ("disc/expert_D", "disc/policy_D", "disc/reward_mean", "ppo/entropy")


DISTRIBUTED_FLAGS = ("distributed", "coordinator_address", "num_processes", "process_id")


@dataclasses.dataclass(frozen=True)
class Algorithm:
  init: Callable[[Any, demos.ExpertData], Any]
  step: Callable[[Any, Any, Any, demos.ExpertData], tuple[Any, dict]]
  policy_fn: Callable[[Any], evaluation.PolicyFn]
  hparams: Callable[..., Any]  # (k, alpha=0.0) -> traced hyper-parameters
  steps_per_step: int      # env steps (bc: gradient steps) one step takes
  default_total: int
  num_envs: int            # environments each run steps (bc: 0)


def ppo_setup(cfg: RunConfig) -> tuple[PPOConfig, Any]:
  recipe = experts.RECIPES[cfg.env]
  ppo_cfg = recipe.config
  if cfg.preset == "smoke":
    ppo_cfg = dataclasses.replace(ppo_cfg, **SMOKE_PPO)
  if cfg.num_envs is not None:
    ppo_cfg = dataclasses.replace(ppo_cfg, num_envs=cfg.num_envs)
  if cfg.policy_min_std is not None:
    ppo_cfg = dataclasses.replace(ppo_cfg, policy_min_std=cfg.policy_min_std)
  if cfg.policy_init_std is not None:  # above the recipe's floor too, not only the flag's
    networks.check_init_std(cfg.policy_init_std, ppo_cfg.policy_min_std, "--policy-init-std")
    ppo_cfg = dataclasses.replace(ppo_cfg, policy_init_std=cfg.policy_init_std)
  overrides = {k: getattr(cfg, k) for k in ("learning_rate", "entropy_cost")
               if getattr(cfg, k) is not None}
  # The learned reward has its own scale: no environment reward scaling.
  hparams = dataclasses.replace(recipe.hparams, reward_scale=1.0, **overrides)
  return ppo_cfg, hparams


def build(cfg: RunConfig, raw_env, expert_data: demos.ExpertData) -> Algorithm:
  """The algorithm of ``cfg``, training on ``raw_env`` (unbatched; ``envs.make``)."""
  ppo_cfg, ppo_hp = ppo_setup(cfg)
  smoke = cfg.preset == "smoke"
  # brax computes observation_size by an eager reset (tens of seconds on a CPU): use the spec.
  obs_size, act_size = envs.TASKS[cfg.env].observation_size, raw_env.action_size
  bc_lr, bc_batch = cfg.bc_recipe()
  bc = BC.create(BCConfig.from_ppo(ppo_cfg, batch_size=bc_batch), act_size)
  bc_hp = BCHParams(learning_rate=bc_lr, entropy_weight=cfg.bc_entropy_weight,
                   l2_weight=cfg.bc_l2_weight)

  if cfg.algo in ("gail", "cgail", "airl"):
    ppo = PPO.create(ppo_cfg, envs.wrap_for_training(raw_env), act_size)
    control = None
    if cfg.generator_control():
      steps = cfg.density_steps or (SMOKE_DENSITY_STEPS if smoke else DENSITY_STEPS)
      control = gc.GeneratorControlConfig(fit_steps=steps, batch_size=bc_batch,
                                          learning_rate=bc_lr, seed=cfg.seed)
    adv = Adversarial.create(ppo, AdversarialConfig(
        algo="airl" if cfg.algo == "airl" else "gail",
        disc_updates=2 if smoke else cfg.disc_updates,
        disc_batch_size=64 if smoke else cfg.disc_batch_size,
        generator_control=control, normalize_reward=cfg.train_normalize_reward()),
        expert_data)

    def init(key, expert):
      k_adv, k_bc, k_fit = jax.random.split(key, 3)
      state = adv.init(k_adv, obs_size, act_size)
      if cfg.init_from_bc:
        bc_state, _ = bc.train_steps(bc_hp.as_arrays(), bc.init(k_bc, expert), k_fit,
                                     expert, cfg.init_from_bc)
        state = state.replace(ppo=warm_start(state.ppo, bc_state))
      return state

    return Algorithm(
        init=init, step=adv.train_step,
        policy_fn=lambda s: evaluation.gaussian_policy_fn(
            ppo.actor_critic, s.ppo.params["policy"], s.ppo.obs_stats,
            obs_clip=ppo.config.obs_clip),
        hparams=lambda k, alpha=0.0: AdversarialHParams(ppo_hp, k, cfg.disc_learning_rate,
                                                        alpha),
        steps_per_step=ppo_cfg.steps_per_iteration,
        default_total=(2 * ppo_cfg.steps_per_iteration if smoke else
                       IMITATION_STEPS.get(cfg.env, DEFAULT_IMITATION_STEPS)),
        num_envs=ppo_cfg.num_envs)

  if cfg.algo == "bc":
    return Algorithm(
        init=bc.init, step=bc.train_step, policy_fn=bc.policy_fn,
        hparams=lambda k, alpha=0.0: bc_hp, steps_per_step=1,
        default_total=20 if smoke else 100_000, num_envs=0)

  expert = experts.load(cfg.env)
  dagger_cfg = DAggerConfig(
      num_envs=8 if smoke else min(ppo_cfg.num_envs, 256),
      rollout_length=20 if smoke else 200,
      bc_steps_per_round=5 if smoke else cfg.dagger_rounds_steps,
      capacity=expert_data.num_transitions + 20 * (8 * 20 if smoke else 256 * 200),
      bc=bc.config)
  dagger = DAgger.create(dagger_cfg, envs.wrap_for_training(raw_env), act_size,
                         expert.mean_action)
  return Algorithm(
      init=dagger.init, step=lambda h, s, k, e: dagger.round_step(h, s, k),
      policy_fn=dagger.policy_fn, hparams=lambda k, alpha=0.0: DAggerHParams(bc_hp),
      steps_per_step=dagger_cfg.rows_per_round,
      default_total=2 * dagger_cfg.rows_per_round if smoke else 20 * dagger_cfg.rows_per_round,
      num_envs=dagger_cfg.num_envs)


def run_grid(cfg: RunConfig) -> list[tuple[float, float, int]]:
  """Every run's (k, alpha, seed), seeds innermost."""
  ks = cfg.ks() if cfg.algo in ("cgail", "airl") else [0.0]
  alphas = cfg.alphas() if cfg.generator_control() else [0.0]
  return [(k, a, cfg.seed + j) for k in ks for a in alphas for j in range(cfg.seeds)]


def grid(cfg: RunConfig) -> list[tuple[float, int]]:
  """Every run's (k, seed): ``run_grid`` without alpha."""
  return [(k, s) for k, _, s in run_grid(cfg)]


def run_label(k: float, alpha: float, seed: int, with_alpha: bool) -> str:
  return f"k={k:g},alpha={alpha:g},seed={seed}" if with_alpha else f"k={k:g},seed={seed}"


def warn_outside_theory(cfg: RunConfig) -> None:
  """One stderr line when a (k, alpha != 0) lies outside Assumption 4.1."""
  if not cfg.generator_control():
    return
  lam = ppo_setup(cfg)[1].entropy_cost
  points = sorted({(k, a) for k, a, _ in run_grid(cfg)})
  message = gc.region_warning(points, float(lam))
  if message and sharding.is_main():
    print(f"warning: {message}", file=sys.stderr)


def stack(trees):
  return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def config_record(cfg: RunConfig) -> dict:
  """config.json: the flags, with BC's task defaults written out (the exact settings)."""
  bc_lr, bc_batch = cfg.bc_recipe()
  cfg = dataclasses.replace(cfg, bc_learning_rate=bc_lr, bc_batch_size=bc_batch)
  return {k: (str(v) if isinstance(v, Path) else v) for k, v in dataclasses.asdict(cfg).items()}


def solver_record(task: str) -> dict | None:
  """The MJX solver settings ``task`` trains under (``envs.make``'s "tuned"; None for a
  task MJX does not simulate): config.json keeps them, as TUNED may move."""
  settings = envs.solver_lib.resolve(task, "tuned")
  return settings.as_dict() if settings is not None else None


def from_record(record: dict) -> RunConfig:
  """The RunConfig of a config.json's ``args`` (``config_record``); unknown keys dropped."""
  fields = {f.name: f for f in dataclasses.fields(RunConfig)}
  values = {k: (Path(v) if v is not None and k in ("demos", "out", "resume") else v)
            for k, v in record.items() if k in fields}
  return RunConfig(**values)


@dataclasses.dataclass(frozen=True)
class Sweep:
  """A sweep's inputs laid out over the devices (``place_sweep``)."""
  mesh: Any
  num_runs: int  # padded to a multiple of the device count
  per_run: Any  # the sharding of per-run leaves
  hparams: Any
  keys: Any
  expert_data: Any
  state: Any


def place_sweep(alg: Algorithm, hparams: list, seeds: list[int], expert_data,
                num_devices: int) -> Sweep:
  """R runs (their hparams and seeds) initialised and laid out over ``num_devices``
  devices (``sharding.py``): R is padded to a multiple of them with copies of the last run,
  every per-run leaf is split along the runs, the expert data is replicated."""
  mesh = sharding.make_mesh(num_devices)
  padded = sharding.padded_runs(len(hparams), mesh.size)
  per_run = sharding.over_runs(mesh) if padded > 1 else sharding.replicated(mesh)
  stacked = sharding.put(stack([h.as_arrays() for h in sharding.pad(hparams, padded)]),
                         per_run)
  split = [jax.random.split(jax.random.PRNGKey(s)) for s in sharding.pad(seeds, padded)]
  init_keys = sharding.put(stack([k[0] for k in split]), per_run)
  keys = sharding.put(stack([k[1] for k in split]), per_run)
  expert_data = sharding.put(expert_data, sharding.replicated(mesh))
  state = jax.jit(jax.vmap(alg.init, in_axes=(0, None)))(init_keys, expert_data)
  state = sharding.place_state(state, mesh, padded)
  return Sweep(mesh, padded, per_run, stacked, keys, expert_data, state)


def run(cfg: RunConfig) -> Path:
  """Validates everything, then trains; returns the run directory."""
  # The code this process runs is the checkout's now, not at the end of a run of hours
  # (commits may land meanwhile): config.json and eval.json both record this one.
  commit = cli.git_commit()
  if cfg.distributed:  # before anything touches a device
    sharding.initialize(cfg.coordinator_address, cfg.num_processes, cfg.process_id)
  resume = cfg.resume
  if resume is not None:
    run_dir = runs.RunDir.open(resume)
    cluster = {k: getattr(cfg, k) for k in DISTRIBUTED_FLAGS}  # this process's own
    cfg = dataclasses.replace(from_record(run_dir.config["args"]), resume=resume,
                              max_seconds=cfg.max_seconds, **cluster)
  cfg.validate()
  spec = envs.task_spec(cfg.env)
  warn_outside_theory(cfg)
  expert_data = demos.load(cfg.env, cfg.demos)
  meta = expert_data.meta
  expert_data = expert_data.replace(meta={})  # static fields must be hashable under jit
  raw_env = envs.make(cfg.env)  # evaluation: always the standard task
  train_env = (envs.make(cfg.env, fixed_horizon=True)
               if cfg.train_fixed_horizon() and spec.terminates else raw_env)
  alg = build(cfg, train_env, expert_data)
  pairs = run_grid(cfg)
  with_alpha = cfg.generator_control()
  labels = [run_label(k, a, s, with_alpha) for k, a, s in pairs]
  total = cfg.total_steps or alg.default_total
  iters = max(1, math.ceil(total / alg.steps_per_step / cfg.chunks))
  steps_per_chunk = iters * alg.steps_per_step
  num_devices = sharding.device_count(cfg.devices)
  sharding.check_env_split(len(pairs), alg.num_envs, num_devices)

  if resume is None:
    out = cfg.out
    if out is None:  # on several hosts process 0's clock names it, or each would pick its own
      stamp = cli.timestamp(float(sharding.broadcast(np.float64(time.time()))))
      out = Path("runs") / f"{cfg.env}-{cfg.algo}-{stamp}"
    run_dir = runs.RunDir.create(out, {
        "args": config_record(cfg), "runs": labels, "iterations_per_chunk": iters,
        "observation_size": spec.observation_size, "action_size": spec.action_size,
        "demos": str(demos.demo_path(cfg.env, cfg.demos)), "commit": commit,
        "devices": num_devices, "fixed_horizon": cfg.train_fixed_horizon(),
        "normalize_reward": cfg.train_normalize_reward(),
        "solver": solver_record(cfg.env),
        "device": cli.device_description()}, force=cfg.force)
  note = runs.accelerator_note()
  if note and sharding.is_main():
    hours = len(pairs) * steps_per_chunk * cfg.chunks / CPU_STEPS_PER_S / 3600
    print(f"note: {note}; this run ({len(pairs)} x {steps_per_chunk * cfg.chunks:,} steps) "
          f"is likely to take about {hours:.2g} h of stepping here, plus 1-3 min of "
          f"compilation (--preset smoke takes a few minutes)",
          file=sys.stderr)

  sweep = place_sweep(alg, [alg.hparams(k, a) for k, a, _ in pairs],
                      [s for _, _, s in pairs], expert_data, num_devices)
  hparams, state, keys, expert_data = sweep.hparams, sweep.state, sweep.keys, sweep.expert_data
  start = 0
  if resume is not None:
    start, tree = run_dir.restore_checkpoint({"state": state, "key": keys})
    state = sharding.place_state(tree["state"], sweep.mesh, sweep.num_runs)
    keys = sharding.put(tree["key"], sweep.per_run)

  chunk = jax.jit(jax.vmap(
      lambda h, s, k, e: scan_steps(lambda h_, s_, k_: alg.step(h_, s_, k_, e), iters)(h, s, k),
      in_axes=(0, 0, 0, None)))

  def chunk_fn(state, keys):
    split = jax.vmap(jax.random.split)(keys)
    state, metrics = chunk(hparams, state, split[:, 1], expert_data)
    return state, split[:, 0], jax.tree.map(lambda x: x[:len(pairs)], metrics)

  eval_all = jax.jit(jax.vmap(
      lambda s, k: evaluation.evaluate(raw_env, alg.policy_fn(s), k, cfg.eval_episodes)[0],
      in_axes=(0, None)))

  def evaluate(state, chunk_index):
    returns = sharding.to_host(eval_all(state, jax.random.PRNGKey(10_000 + chunk_index)))
    returns = returns[:len(pairs)]  # drop the padding runs
    means = returns.mean(axis=1)
    norm = np.asarray(scores.normalized_score(means, meta))
    row = {"eval/return": float(means.mean()), "eval/normalized_score": float(norm.mean())}
    for label, m, n in zip(labels, means, norm):
      row[f"eval/return[{label}]"] = float(m)
      row[f"eval/normalized_score[{label}]"] = float(n)
    evaluate.last = (returns, norm)
    return row

  started = time.time()
  state, keys, done = loop.train_loop(
      run_dir, chunk_fn, state, keys, start_chunk=start, num_chunks=cfg.chunks,
      env_steps_per_chunk=steps_per_chunk, evaluate=evaluate, max_seconds=cfg.max_seconds,
      desc=f"{cfg.algo} {cfg.env}", postfix_key="eval/normalized_score",
      summarize=lambda m: runs.host_scalars_per_run(m, labels, PER_RUN_METRICS))
  if not hasattr(evaluate, "last"):
    evaluate(state, done)
  returns, norm = evaluate.last
  results = [{"k": k, **({"alpha": a} if with_alpha else {}), "seed": s,
              "return_mean": float(r.mean()), "return_std": float(r.std()),
              "normalized_score": float(n)} for (k, a, s), r, n in zip(pairs, returns, norm)]
  run_dir.write_json("eval.json", {
      "task": cfg.env, "algo": cfg.algo, "chunks_done": done, "chunks": cfg.chunks,
      "steps_per_run": done * steps_per_chunk, "eval_episodes": cfg.eval_episodes,
      "wall_s_this_session": time.time() - started, "device": cli.device_description(),
      "commit": commit, "runs": results})
  if not sharding.is_main():
    return run_dir.path
  for r, label in zip(results, labels):
    print(f"{cfg.env} {cfg.algo} {label.replace(',', ' ')}: return "
          f"{r['return_mean']:.1f} +- {r['return_std']:.1f}, normalised "
          f"{r['normalized_score']:.3f}")
  print(f"run directory: {run_dir.path}")
  return run_dir.path
