"""What ``experiments/run.py`` runs: any algorithm, a vmapped grid of (k, alpha, seed)
runs, through the shared host loop, run directory, evaluation and checkpoints.

The flags resolve once (``settings.resolve``: the run's ``Settings``, which config.json
records, ``records``); ``build`` reduces the algorithm to an ``Algorithm``:
``init(key, expert)``, a pure ``step(hparams, state, key, expert)``, the policy it
evaluates, and its traced hyper-parameters for a given k and alpha. The runner stacks one
hyper-parameter set and one key per run (k x alpha x seeds), lays them over the devices
(``sharding``) and ``jax.vmap``s init, the chunk of steps (``step.make_chunk``) and the
evaluation over them, so the whole grid is one XLA program, which ``loop.train_loop``
calls chunk by chunk (a new run's init beside chunk 1's compile, ``ahead``); run (k_i,
seed_j) is the same computation as the solo run with that k and seed. alpha (the
generator's controller, ``generator_control``) joins the grid only when some value is not 0.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from cgail_jax import envs, evaluation
from cgail_jax.data import demos, scores
from cgail_jax.envs import nonfinite
from cgail_jax.host import ahead, cli, interrupts, loop, records, rundir, sharding
from cgail_jax.host.build import Algorithm, build, check_demos
from cgail_jax import generator_control as gc
from cgail_jax.host.config import RunConfig
from cgail_jax.host.settings import Settings, announce_recipe_from, check_num_envs, resolve
from cgail_jax.step import iterations_per_chunk, make_chunk

RUN_SCRIPT = Path(__file__).resolve().parents[2] / "experiments" / "run.py"
# Training scalars metrics.csv (and TensorBoard) also keep per run, "name[k=..,seed=..]": one
# seed's rise and fall read against its D, and whether it stands, falls or sits at the cap.
PER_RUN_METRICS = ("disc/expert_D", "disc/policy_D", "disc/reward_mean", "ppo/entropy",
                   *(f"disc/{n}" for n in ("expert_D_std", "policy_D_std", "expert_at_cap",
                                          "policy_at_cap", "reward_std")),
                   "env/episode_length", "env/unhealthy_fraction")


START_KEY = 19_999  # the warm-started policies' evaluation before training; chunk i's: 10_000 + i


def warm_start_record(run_dir: rundir.RunDir, means, norm, labels, episodes: int) -> None:
  """start.json: every run's BC-warm-started policy scored before any adversarial step
  (mean return and normalised score per run), and one line saying its mean and lowest."""
  run_dir.write_json("start.json", {
      "what": "each run's policy after its BC warm start, before any adversarial step",
      "eval_episodes": episodes, "key": START_KEY,
      "runs": [{"run": label, "return_mean": float(m), "normalized_score": float(n)}
               for label, m, n in zip(labels, means, norm)]})
  if sharding.is_main():
    low = int(np.argmin(norm))
    print(f"BC warm start, before training: normalised {norm.mean():.3f} mean, "
          f"{norm[low]:.3f} lowest ({labels[low]})", file=sys.stderr)


DISTRIBUTED_FLAGS = ("distributed", "coordinator_address", "num_processes", "process_id")


def warn_outside_theory(s: Settings) -> None:
  """One stderr line when a (k, alpha != 0) lies outside Assumption 4.1."""
  if not s.generator_control:
    return
  lam = s.imitation.hparams.ppo.entropy_cost
  points = sorted({(k, a) for k, a, _ in s.runs})
  message = gc.region_warning(points, float(lam))
  if message and sharding.is_main():
    print(f"warning: {message}", file=sys.stderr)


def stack(trees):
  return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


@dataclasses.dataclass(frozen=True)
class Sweep:
  """A sweep's inputs laid out over the devices (``place_sweep``)."""
  mesh: Any
  num_runs: int  # padded to a multiple of the device count
  per_run: Any  # the sharding of per-run leaves
  hparams: Any
  keys: Any
  expert_data: Any
  state: Any  # or an ``ahead.Pending`` one


def chunk_program(alg: Algorithm, iterations: int, placed: "Sweep | None" = None):
  """``iterations`` training steps of every run of a sweep as one jitted program:
  (hparams, state, keys [runs], expert) -> (state, metrics [runs, iterations]); the state
  comes back laid out as ``placed`` laid it (else XLA may choose another, and the next chunk
  compile again)."""
  layout = None if placed is None else (ahead.layout(placed.state), placed.per_run)
  return make_chunk(alg.step, iterations, out_shardings=layout)


def eval_program(alg: Algorithm, env, episodes: int,
                 episode_length: int = envs.EPISODE_LENGTH):
  """Deterministic evaluation of every run of a sweep, jitted: (state, key) ->
  ``evaluation.Episodes`` [runs, episodes] on the standard task ``env``."""
  return jax.jit(jax.vmap(
      lambda s, k: evaluation.evaluate(env, alg.policy_fn(s), k, episodes, episode_length),
      in_axes=(0, None)))


def place_sweep(alg: Algorithm, hparams: list, seeds: list[int], expert_data,
                num_devices: int, ahead_of_chunk: bool = False) -> Sweep:
  """R runs (their hparams and seeds) initialised and laid out over ``num_devices``
  devices (``sharding.py``): R is padded to a multiple of them with copies of the last run,
  every per-run leaf is split along the runs, the expert data is replicated.
  ``ahead_of_chunk``: the state an ``ahead.Pending``, made while chunk 1 compiles."""
  mesh = sharding.make_mesh(num_devices)
  padded = sharding.padded_runs(len(hparams), mesh.size)
  per_run = sharding.over_runs(mesh) if padded > 1 else sharding.replicated(mesh)
  stacked = sharding.put(stack([h.as_arrays() for h in sharding.pad(hparams, padded)]),
                         per_run)
  split = [jax.random.split(jax.random.PRNGKey(s)) for s in sharding.pad(seeds, padded)]
  init_keys = sharding.put(stack([k[0] for k in split]), per_run)
  keys = sharding.put(stack([k[1] for k in split]), per_run)
  expert_data = sharding.put(expert_data, sharding.replicated(mesh))
  init = jax.jit(jax.vmap(alg.init, in_axes=(0, None)))
  make = lambda: sharding.place_state(init(init_keys, expert_data), mesh, padded)
  if ahead_of_chunk:
    shapes = jax.eval_shape(init, init_keys, expert_data)
    state = ahead.Pending(make, ahead.abstract(
        shapes, sharding.state_layout(shapes, mesh, padded)))
  else:
    state = make()
  return Sweep(mesh, padded, per_run, stacked, keys, expert_data, state)


def start_chunk(run_dir: rundir.RunDir) -> int:
  """The last complete checkpoint's chunk, 0 for none."""
  latest = run_dir.latest_checkpoint()
  return latest[0] if latest else 0


def announce(run_dir: rundir.RunDir, script: Path, *resume_args: str) -> list[str]:
  """Once the run directory exists, before anything compiles: an interruption from here on
  names the run and its ``--resume`` command (returned), and on a CPU a note says so."""
  command = interrupts.script_command(script, "--resume", run_dir.path, *resume_args)
  interrupts.watch(run_dir.path, command, start_chunk(run_dir))
  note = rundir.accelerator_note()
  if note and sharding.is_main():
    print(f"note: {note}; a time estimate follows the first chunk", file=sys.stderr)
  return command


def train_chunks(run_dir: rundir.RunDir, chunk_fn: loop.ChunkFn, state, key,
                 resume_command: list[str], *, num_chunks: int,
                 place: Callable[[dict], tuple[Any, Any]] = lambda t: (t["state"], t["key"]),
                 **loop_args):
  """The host path every trainer (run.py's and the experts') goes through: a resumed run's
  last checkpoint restored into ``state`` and ``key``'s structure (``place`` lays it out
  on the devices), then ``loop.train_loop`` from the chunk after it. Returns (state, key,
  chunks_done)."""
  start = start_chunk(run_dir)
  if start:
    _, tree = run_dir.restore_checkpoint({"state": state, "key": key})
    state, key = place(tree)
  return loop.train_loop(run_dir, chunk_fn, state, key, start_chunk=start,
                         num_chunks=num_chunks, resume_command=resume_command, **loop_args)


def run(cfg: RunConfig) -> Path:
  """Validates everything, then trains; returns the run directory."""
  began = time.time()  # --max-seconds counts the set-up too (demos, envs, BC warm start)
  # The code this process runs is the checkout's now, not at the end of a run of hours
  # (commits may land meanwhile): config.json and eval.json both record this one.
  commit = cli.git_commit()
  interrupts.forget()  # a script's earlier run (reproduce.py runs several) is not this one
  if cfg.distributed:  # before anything touches a device
    sharding.initialize(cfg.coordinator_address, cfg.num_processes, cfg.process_id)
  resume, recorded = cfg.resume, None
  if resume is not None:
    run_dir = rundir.RunDir.open(resume)
    recorded = records.migrate(run_dir.config)  # as today's code would have written it
    cluster = {k: getattr(cfg, k) for k in DISTRIBUTED_FLAGS}  # this process's own
    cfg = dataclasses.replace(records.flags_from(recorded), resume=resume,
                              max_seconds=cfg.max_seconds, **cluster)
  s = resolve(cfg)
  changed = (records.recipe_changes(s, recorded.get("recipe"))
             if recorded is not None and s.adversarial else [])
  if changed:
    raise rundir.RunError(
        f"{resume}: the imitation recipe changed since this run started ({changed[0]}"
        f"{f' and {len(changed) - 1} more' if len(changed) > 1 else ''}); resume it at "
        f"its commit, {recorded.get('commit', 'in config.json')}")
  made_by = {"commit": commit, "hashes": records.run_hashes(s)}  # this session's, as commit
  # traced under it, so every program of the run (BC warm start, chunks, evaluations) has it
  with s.precision():
    return _train(s, run_dir if resume is not None else None, made_by, began)


@dataclasses.dataclass
class Evaluations:
  """A sweep's evaluations in one session, the host loop's ``evaluate``: after the chunks
  ``at`` (--eval-points'), blank cells after the others. ``clock``: the longest evaluation,
  compilation left out (what one after the loop will take); ``seen``: the last chunk the
  loop ran; ``last``: the latest evaluation, (returns float [runs, episodes], normalised
  scores [runs], episodes that met a non-finite step [runs]), the padding runs dropped."""

  program: Callable[[Any, Any], evaluation.Episodes]  # ``eval_program``'s
  meta: dict  # the demos' sidecar: the normalised score's references
  labels: list[str]
  at: frozenset[int]
  clock: loop.Longest = dataclasses.field(default_factory=loop.Longest)
  seen: int | None = None
  last: tuple | None = None

  @property
  def names(self) -> list[str]:
    return ["eval/return", "eval/normalized_score",
            *(f"eval/{n}[{label}]" for label in self.labels
              for n in ("return", "normalized_score"))]

  def score(self, state, key: int):
    """Every run's episode returns, their means and normalised scores, and how many of its
    episodes met a non-finite step, the padding dropped."""
    n = len(self.labels)
    out = self.clock(lambda: sharding.to_host(self.program(state, jax.random.PRNGKey(key))))
    returns, bad = out.returns[:n], out.nonfinite[:n].sum(axis=1)
    means = returns.mean(axis=1)
    return returns, means, np.asarray(scores.normalized_score(means, self.meta)), bad

  def __call__(self, state, chunk_index: int, always: bool = False) -> dict:
    """The chunk's eval/ scalars; blank after a chunk --eval-points leaves out."""
    self.seen = chunk_index
    if not (always or chunk_index in self.at):
      return dict.fromkeys(self.names, "")
    returns, means, norm, bad = self.score(state, 10_000 + chunk_index)
    row = {"eval/return": float(means.mean()), "eval/normalized_score": float(norm.mean())}
    for label, m, n in zip(self.labels, means, norm):
      row[f"eval/return[{label}]"] = float(m)
      row[f"eval/normalized_score[{label}]"] = float(n)
    self.last = (returns, norm, bad)
    return row


def _train(s: Settings, run_dir: rundir.RunDir | None, made_by: dict, began: float) -> Path:
  """``run``'s training of the resolved ``s``: into ``run_dir`` when resuming, else into a
  new one; ``made_by``: the session's commit and ``run_hashes``, which config.json (the
  first session's) and eval.json (the last's) record; ``began``: the run's start, which
  --max-seconds counts from."""
  cfg, spec = s.flags, s.spec
  resume = cfg.resume
  if resume is None and cfg.out is not None:
    rundir.check_creatable(cfg.out, "--out")
  if s.adversarial:
    check_num_envs(s.imitation.ppo, cfg.num_envs is not None)
  warn_outside_theory(s)
  announce_recipe_from(cfg.env, cfg.recipe_from, s.fixed_horizon)
  check_demos(cfg.env, spec, cfg.demos)
  expert_data = demos.load(cfg.env, cfg.demos)
  meta = expert_data.meta
  expert_data = expert_data.replace(meta={})  # static fields must be hashable under jit
  raw_env, train_env = envs.make_eval_and_train(cfg.env, s.fixed_horizon)
  alg = build(s, train_env, expert_data)
  pairs, labels = s.runs, s.labels
  total = cfg.total_steps or alg.default_total
  iters = iterations_per_chunk(total, alg.steps_per_step, cfg.chunks)
  steps_per_chunk = iters * alg.steps_per_step
  num_devices = sharding.device_count(cfg.devices)
  sharding.check_env_split(len(pairs), alg.num_envs, num_devices)

  if resume is None:
    out = cfg.out
    if out is None:  # on several hosts process 0's clock names it, or each would pick its own
      stamp = cli.timestamp(float(sharding.broadcast(np.float64(time.time()))))
      out = Path("runs") / f"{envs.file_name(cfg.env)}-{cfg.algo}-{stamp}"
    run_dir = rundir.RunDir.create(out, records.config_record(
        s, made_by=made_by, iterations_per_chunk=iters, devices=num_devices), force=cfg.force)
  resume_command = announce(run_dir, RUN_SCRIPT)

  # the state made while chunk 1 compiles (ahead.py); a resumed run's is its checkpoint's
  sweep = place_sweep(alg, [alg.hparams(k, a) for k, a, _ in pairs],
                      [seed for _, _, seed in pairs], expert_data, num_devices,
                      ahead_of_chunk=resume is None and ahead.worthwhile())
  hparams, state, keys, expert_data = sweep.hparams, sweep.state, sweep.keys, sweep.expert_data

  chunk = chunk_program(alg, iters, sweep)

  def chunk_fn(state, keys):
    split = jax.vmap(jax.random.split)(keys)
    if isinstance(state, ahead.Pending):  # chunk 1: compiled while the state is made
      chunk.lower(hparams, state.abstract, split[:, 1], expert_data).compile()
      state = state.result()
    state, metrics = chunk(hparams, state, split[:, 1], expert_data)
    return state, split[:, 0], jax.tree.map(lambda x: x[:len(pairs)], metrics)

  program = eval_program(alg, raw_env, cfg.eval_episodes, spec.episode_length)
  if isinstance(state, ahead.Pending):  # compiled beside chunk 1 too
    program = state.then_compile(program, state.abstract, jax.random.PRNGKey(0))
  evaluate = Evaluations(program, meta, labels,
                         loop.evaluation_chunks(cfg.chunks, cfg.eval_points))
  if resume is None and s.adversarial and s.imitation.init_from_bc:
    state = ahead.resolved(state)
    warm_start_record(run_dir, *evaluate.score(state, START_KEY)[1:3], labels,
                      cfg.eval_episodes)
  # Stopped early after a chunk --eval-points leaves out, a run is evaluated after the loop,
  # which then keeps that evaluation's time free (timed now, if nothing has timed one).
  after_loop = len(evaluate.at) < cfg.chunks
  if cfg.max_seconds is not None and after_loop and not evaluate.clock.seconds:
    state = ahead.resolved(state)
    evaluate.score(state, START_KEY)

  started = time.time()
  state, keys, done = train_chunks(
      run_dir, chunk_fn, state, keys, resume_command, num_chunks=cfg.chunks,
      place=lambda tree: (sharding.place_state(tree["state"], sweep.mesh, sweep.num_runs),
                          sharding.put(tree["key"], sweep.per_run)),
      env_steps_per_chunk=steps_per_chunk, evaluate=evaluate, max_seconds=cfg.max_seconds,
      started=began, desc=f"{cfg.algo} {cfg.env}", postfix_key="eval/normalized_score",
      summarize=lambda m: rundir.host_scalars_per_run(m, labels, PER_RUN_METRICS),
      task=cfg.env, reserve=lambda: evaluate.clock.seconds if after_loop else 0.0,
      setup_from=cli.setup_start(began))
  if evaluate.seen is not None and evaluate.seen not in evaluate.at:
    # stopped early after a chunk --eval-points left out: evaluate it, fill its row
    rundir.fill_last_row(run_dir.path, evaluate(state, evaluate.seen, always=True))
  if evaluate.last is None:  # no chunk ran this session (a finished run resumed)
    evaluate(state, done, always=True)
  returns, norm, bad = evaluate.last
  with_alpha = s.generator_control
  results = [{"k": k, **({"alpha": a} if with_alpha else {}), "seed": seed,
              "return_mean": float(r.mean()), "return_std": float(r.std()),
              "normalized_score": float(n), "nonfinite_episodes": int(b)}
             for (k, a, seed), r, n, b in zip(pairs, returns, norm, bad)]
  history = rundir.read_metrics(run_dir.path)
  run_dir.write_json("eval.json", {
      "task": cfg.env, "algo": cfg.algo, "chunks_done": done, "chunks": cfg.chunks,
      "steps_per_run": done * steps_per_chunk, "eval_episodes": cfg.eval_episodes,
      "nonfinite_resets": int(sum(history.get(nonfinite.METRIC, []))),
      "wall_s_this_session": time.time() - started, "device": cli.device_description(),
      **made_by, "runs": results})
  if not sharding.is_main():
    interrupts.raise_if_requested()
    return run_dir.path
  for r, label in zip(results, labels):
    print(f"{cfg.env} {cfg.algo} {label.replace(',', ' ')}: return "
          f"{r['return_mean']:.1f} +- {r['return_std']:.1f}, normalised "
          f"{r['normalized_score']:.3f}")
  print(f"run directory: {run_dir.path}")
  interrupts.raise_if_requested()
  return run_dir.path
