"""Aggregate throughput of a controlled-GAIL sweep laid out over 1, 2, 4, ... devices (issue 9).

The sweep (--runs runs: the gains --k x seeds, seeds innermost, cut to --runs) is built with
``RunConfig`` and ``build.build``/``Settings.runs``, and spread over G devices by
``runner.place_sweep``, the layout ``runner.run`` uses (``sharding.py``: runs padded to a
multiple of G, split along the runs). For each G, in its own process so compile caches
and peak memory don't mix, the vmapped scan of --iterations training steps is compiled and
timed once; throughput counts the real runs only, not the padding copies. Every result is
printed as one ``RESULT {json}`` line when its process ends, so a run cut short keeps them.

  python benchmarks/sweep_scaling.py --task ant                       # GPUs: 1, 2, 4, ...
  XLA_FLAGS=--xla_force_host_platform_device_count=4 python benchmarks/sweep_scaling.py \
      --task pointmass --runs 8 --sweep-envs 8 --iterations 2 --no-save   # CPU smoke

On a CPU the forced host devices share the same cores: the smoke checks the path, not the
scaling.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import subprocess
import sys
import time

import tyro

import common
from cgail_jax.host import cli


@dataclasses.dataclass
class Args:
  task: str = "ant"
  runs: int = 16
  """Runs in the sweep: the --k gains x ceil(runs / #gains) seeds, seeds innermost, the
  first --runs of them."""
  k: str = "0,0.1,1,10"
  """Controller gains of the sweep, comma separated (0 is plain GAIL)."""
  sweep_envs: int = 1024
  """Environments per run."""
  iterations: int = 10
  """Training iterations per run, timed after compilation."""
  device_counts: str | None = None
  """Device counts to measure, comma separated (default: 1, 2, 4, ... up to every device
  JAX sees, and that total if it is not a power of two)."""
  only: int | None = None
  """Measure this device count in this process and print its RESULT line (used internally)."""
  save: bool = True


def sweep_config(args: Args):
  """The ``RunConfig`` whose grid holds at least --runs runs (validated)."""
  from cgail_jax.host.config import RunConfig
  ks = RunConfig(k=args.k).ks()
  cfg = RunConfig(env=args.task, algo="cgail", k=args.k, seeds=math.ceil(args.runs / len(ks)),
                  num_envs=args.sweep_envs)
  cfg.validate()
  return cfg


def check(args: Args) -> None:
  """Every error a user can cause, found before any process touches a device."""
  from cgail_jax import envs
  from cgail_jax.host.settings import imitation_recipe
  from cgail_jax.data import demos
  envs.task_spec(args.task)
  for name in ("runs", "sweep_envs", "iterations"):
    if getattr(args, name) < 1:
      raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
  cfg = sweep_config(args)
  try:
    imitation_recipe(cfg).ppo.validate()
  except ValueError as e:
    raise ValueError(f"--sweep-envs {args.sweep_envs}: {e}") from None
  demos.read_trajectories(args.task)  # numpy only: no device is initialised here


def visible_devices() -> tuple[int, str]:
  """(count, description) of the devices JAX sees, asked of a child process so that this
  one never initialises (and on a GPU preallocates) the devices its children measure."""
  code = ("import json, jax; d = jax.devices(); print(json.dumps([len(d), "
          "f\"{len(d)}x {getattr(d[0], 'device_kind', d[0].platform)} ({d[0].platform})\"]))")
  proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
  if proc.returncode != 0:
    raise RuntimeError(f"could not list the devices:\n{proc.stderr[-2000:]}")
  count, description = json.loads(proc.stdout.strip().splitlines()[-1])
  return count, description


def device_counts(text: str | None, available: int) -> list[int]:
  if text is None:
    counts = [2**i for i in range(available.bit_length()) if 2**i <= available]
    return counts + ([available] if available not in counts else [])
  try:
    counts = [int(v) for v in text.split(",") if v.strip()]
  except ValueError:
    raise ValueError(f"--device-counts {text!r}: expected integers separated by commas"
                     ) from None
  if not counts:
    raise ValueError("--device-counts needs at least one value")
  for g in counts:
    if g < 1 or g > available:
      raise ValueError(f"--device-counts {text}: {g} devices asked for, JAX sees "
                       f"{available} device(s)")
  return sorted(set(counts))


def peak_bytes(devices) -> float | None:
  """The largest peak allocation over ``devices`` (None where the backend keeps no stats)."""
  peaks = [(d.memory_stats() or {}).get("peak_bytes_in_use") for d in devices]
  peaks = [p for p in peaks if p is not None]
  return float(max(peaks)) if peaks else None


def layout(tree) -> dict:
  """How the leaves of ``tree`` lie on the devices: how many devices each spans, and how
  many are partitioned (a shard smaller than the leaf) rather than replicated."""
  import jax
  leaves = jax.tree.leaves(tree)
  spans = sorted({len(x.sharding.device_set) for x in leaves})
  split = sum(x.sharding.shard_shape(x.shape) != x.shape for x in leaves)
  return {"leaves": len(leaves), "devices_per_leaf": spans, "partitioned": int(split)}


def collectives(compiled) -> int:
  """Cross-device operations in a compiled program's HLO: runs that share nothing need none."""
  ops = r"\b(?:all-reduce|all-gather|all-to-all|reduce-scatter|collective-permute)(?:-start)?\("
  return len(re.findall(ops, compiled.as_text()))


def measure(args: Args, num_devices: int) -> dict:
  """One device count: runner.run's layout of the sweep, compiled and timed."""
  import jax
  from cgail_jax import envs
  from cgail_jax.host import build, runner, sharding
  from cgail_jax.host.settings import resolve
  from cgail_jax.data import demos
  from cgail_jax.step import scan_steps

  settings = resolve(sweep_config(args))
  raw_env = envs.make(args.task)
  expert = demos.load(args.task).replace(meta={})  # static fields must be hashable
  alg = build.build(settings, raw_env, expert)
  pairs = [(k, seed) for k, _, seed in settings.runs][:args.runs]

  # runner.run's layout: R padded to a multiple of G, every per-run input split over the mesh.
  sweep = runner.place_sweep(alg, [alg.hparams(k) for k, _ in pairs], [s for _, s in pairs],
                             expert, sharding.device_count(num_devices))
  mesh, hparams, keys, expert, state = (sweep.mesh, sweep.hparams, sweep.keys,
                                        sweep.expert_data, sweep.state)

  chunk = jax.vmap(
      lambda h, s, k, e: scan_steps(lambda h_, s_, k_: alg.step(h_, s_, k_, e),
                                    args.iterations)(h, s, k),
      in_axes=(0, 0, 0, None))
  compiled, compile_s = common.compile_timed(chunk, hparams, state, keys, expert)
  (out_state, _), seconds = common.timed(compiled, hparams, state, keys, expert)

  placed = layout(out_state)
  assert placed["devices_per_leaf"] == [mesh.size], (
      f"the sweep's output state lies on {placed['devices_per_leaf']} devices, not "
      f"{mesh.size}")
  steps_per_run = args.iterations * settings.imitation.ppo.steps_per_iteration
  return {"devices": mesh.size, "runs": len(pairs), "padded_runs": sweep.num_runs,
          "grid": [[k, s] for k, s in pairs],
          "steps_per_run": steps_per_run, "steps_per_s": len(pairs) * steps_per_run / seconds,
          "wall_s": seconds, "compile_s": compile_s, "collectives": collectives(compiled),
          "peak_bytes_per_device": peak_bytes(mesh.devices.ravel()), "layout": placed}


def child_command(args: Args, num_devices: int) -> list[str]:
  return [sys.executable, os.path.abspath(__file__), "--task", args.task,
          "--runs", str(args.runs), "--k", args.k, "--sweep-envs", str(args.sweep_envs),
          "--iterations", str(args.iterations), "--only", str(num_devices)]


def run_child(args: Args, num_devices: int) -> dict:
  start = time.time()
  proc = subprocess.run(child_command(args, num_devices), capture_output=True, text=True)
  lines = [l for l in proc.stdout.splitlines() if l.startswith("RESULT ")]
  if proc.returncode != 0 or not lines:
    print(f"{num_devices} device(s): failed (exit {proc.returncode})\n{proc.stderr[-3000:]}",
          file=sys.stderr, flush=True)
    last = proc.stderr.strip().splitlines()[-1:] or [f"exit {proc.returncode}"]
    return {"devices": num_devices, "failed": last[0]}
  result = json.loads(lines[-1][len("RESULT "):])
  result["process_s"] = time.time() - start
  print(lines[-1], flush=True)
  return result


def table(results: list[dict]) -> str:
  base = next((r for r in results if r["devices"] == 1 and "failed" not in r), None)
  rows = []
  for r in results:
    g = r["devices"]
    if "failed" in r:
      rows.append([g, "failed"] + [""] * 8)
      continue
    speedup = r["steps_per_s"] / base["steps_per_s"] if base else None
    peak = r.get("peak_bytes_per_device")
    placed = r["layout"]
    runs = r["runs"] if r["padded_runs"] == r["runs"] else (
        f"{r['runs']} (+{r['padded_runs'] - r['runs']} padding)")
    rows.append([
        g, runs, f"{r['steps_per_s']:,.0f}", f"{speedup:.2f}x" if speedup else "",
        f"{speedup / g:.2f}" if speedup else "", f"{r['wall_s']:.2f}", f"{r['compile_s']:.0f}",
        f"{peak / 2**30:.1f}" if peak else "n/a", r["collectives"],
        f"{placed['partitioned']}/{placed['leaves']} leaves partitioned, over "
        f"{'/'.join(map(str, placed['devices_per_leaf']))}"])
  return common.markdown_table(
      ["devices", "runs", "env steps/s (all runs)", "speed-up vs 1 device", "efficiency",
       "wall s", "compile s", "peak GiB per device", "collectives", "output state"], rows)


def main(args: Args) -> None:
  check(args)
  if args.only is not None:
    print("RESULT " + json.dumps(measure(args, args.only)), flush=True)
    return
  available, description = visible_devices()
  counts = device_counts(args.device_counts, available)
  print(f"{args.runs}-run sweep on {args.task}, {args.sweep_envs} envs per run, "
        f"{args.iterations} iterations, device counts {counts} of {description}", flush=True)
  results = [run_child(args, g) for g in counts]
  text = table(results)
  done = next((r for r in results if "failed" not in r), None)
  if done:
    gains = ",".join(f"{k:g}" for k in sorted({k for k, _ in done["grid"]}))
    seeds = len({s for _, s in done["grid"]})
    text += (f"\n\nControlled-GAIL sweep: {done['runs']} runs (k in {gains} x {seeds} "
             f"seed(s), seeds innermost), {args.sweep_envs} envs per run, {args.iterations} "
             f"iterations = "
             f"{done['steps_per_run']:,} env steps per run, timed once after compilation. "
             f"env steps/s counts real runs only (padding copies excluded). Output state: "
             f"the timed program's state leaves that are partitioned (not replicated) / all "
             f"leaves, and the device count every leaf spans (asserted equal to the device "
             f"count); runs are split over the devices, a single run's environments. collectives: "
             f"cross-device operations (all-reduce, all-gather, ...) in the compiled HLO.")
  print(text)
  if args.save:
    data = {"task": args.task, "runs": args.runs, "k": args.k, "sweep_envs": args.sweep_envs,
            "iterations": args.iterations, "devices_seen": description,
            "commit": cli.git_commit(), "results": results}
    path = common.save_results(f"sweep_scaling_{args.task}",
                               f"Controlled-GAIL sweep scaling over devices on {args.task}",
                               text + "\n", data, "python " + " ".join(sys.argv))
    print(f"saved {path}")


if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: main(tyro.cli(Args, description=__doc__))))
