"""Training throughput of the adversarial step on one task, against raw rollouts and PPO.

Configurations, each in its own process so its peak device memory is its own:
  raw     random-action rollout of the batched env
  ppo     our PPO on the environment reward
  gail    GAIL (k = 0), one run
  cgail   controlled GAIL (k = 1), one run
  sweep   4 k x 5 seeds = 20 runs vmapped in one program (per-run envs: --sweep-envs)

  python benchmarks/adversarial_throughput.py --task ant            # GPU
  python benchmarks/adversarial_throughput.py --task pointmass --num-envs 64 --sweep-envs 16 \
      --iterations 2 --no-save                                      # CPU smoke
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import tyro

import common

CONFIGS = ("raw", "ppo", "gail", "cgail", "sweep")


@dataclasses.dataclass
class Args:
  task: str = "ant"
  num_envs: int = 4096
  sweep_envs: int = 1024
  """Environments per run in the 20-run sweep (sized to fit one 80 GB card)."""
  iterations: int = 10
  """Training iterations timed after compilation."""
  only: str | None = None
  """Run one configuration in this process and print its JSON (used internally)."""
  save: bool = True


def peak_bytes() -> float | None:
  stats = jax.devices()[0].memory_stats() or {}
  peak = stats.get("peak_bytes_in_use")
  return float(peak) if peak is not None else None


def measure(args: Args, name: str) -> dict:
  from cgail_jax import envs
  from cgail_jax.host import build, runner
  from cgail_jax.data import demos
  from cgail_jax.host.config import RunConfig
  from cgail_jax.host.settings import resolve
  from cgail_jax.ppo import PPO
  from cgail_jax.step import scan_steps

  raw_env = envs.make(args.task)
  num_envs = args.sweep_envs if name == "sweep" else args.num_envs
  ks = "0,0.1,1,10" if name == "sweep" else ("1" if name == "cgail" else "0")
  cfg = RunConfig(env=args.task, algo="cgail", k=ks, seeds=5 if name == "sweep" else 1,
                  num_envs=num_envs)
  settings = resolve(cfg)
  ppo_cfg, ppo_hp = settings.imitation.ppo, settings.imitation.hparams.ppo
  steps = args.iterations * ppo_cfg.steps_per_iteration
  key = jax.random.PRNGKey(0)

  if name == "raw":
    env = envs.wrap_for_training(raw_env)
    length = args.iterations * ppo_cfg.num_unrolls * ppo_cfg.unroll_length

    def fn(key):
      state = env.reset(jax.random.split(key, num_envs))
      def step(s, k):
        a = jax.random.uniform(k, (num_envs, env.action_size), minval=-1.0, maxval=1.0)
        return env.step(s, a), ()
      return jax.lax.scan(step, state, jax.random.split(key, length))[0].obs
    compiled, compile_s = common.compile_timed(fn, key)
    _, seconds = common.timed(compiled, key)
    return {"runs": 1, "steps_per_s": num_envs * length / seconds, "compile_s": compile_s,
            "peak_bytes": peak_bytes()}

  obs_size = envs.task_spec(args.task).observation_size
  if name == "ppo":
    ppo = PPO.create(ppo_cfg, envs.wrap_for_training(raw_env), raw_env.action_size)
    state = jax.jit(ppo.init, static_argnums=1)(key, obs_size)
    fn = lambda h, s, k: scan_steps(ppo.train_step, args.iterations)(h, s, k)[0]
    compiled, compile_s = common.compile_timed(fn, ppo_hp.as_arrays(), state, key)
    _, seconds = common.timed(compiled, ppo_hp.as_arrays(), state, key)
    return {"runs": 1, "steps_per_s": steps / seconds, "compile_s": compile_s,
            "peak_bytes": peak_bytes()}

  expert = demos.load(args.task).replace(meta={})
  alg = build.build(settings, raw_env, expert)
  pairs = [(k, seed) for k, _, seed in settings.runs]
  hp = runner.stack([alg.hparams(k).as_arrays() for k, _ in pairs])
  keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(len(pairs)))
  state = jax.jit(jax.vmap(alg.init, in_axes=(0, None)))(keys, expert)
  fn = jax.vmap(lambda h, s, k, e: scan_steps(
      lambda h_, s_, k_: alg.step(h_, s_, k_, e), args.iterations)(h, s, k)[0],
      in_axes=(0, 0, 0, None))
  compiled, compile_s = common.compile_timed(fn, hp, state, keys, expert)
  _, seconds = common.timed(compiled, hp, state, keys, expert)
  return {"runs": len(pairs), "steps_per_s": len(pairs) * steps / seconds,
          "wall_s": seconds, "compile_s": compile_s, "peak_bytes": peak_bytes()}


def main(args: Args) -> None:
  if args.only is not None:
    print("RESULT " + json.dumps(measure(args, args.only)), flush=True)
    return
  results = {}
  for name in CONFIGS:
    cmd = [sys.executable, __file__, "--task", args.task, "--num-envs", str(args.num_envs),
           "--sweep-envs", str(args.sweep_envs), "--iterations", str(args.iterations),
           "--only", name]
    start = time.time()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    lines = [l for l in proc.stdout.splitlines() if l.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
      print(f"{name}: failed\n{proc.stderr[-2000:]}", file=sys.stderr)
      results[name] = {"failed": proc.stderr.strip().splitlines()[-1:]}
      continue
    results[name] = json.loads(lines[-1][len("RESULT "):])
    results[name]["process_s"] = time.time() - start
    print(name, results[name], flush=True)
  raw = results.get("raw", {}).get("steps_per_s")
  rows = []
  for name in CONFIGS:
    r = results[name]
    if "failed" in r:
      rows.append([name, "failed", "", "", "", ""])
      continue
    peak = f"{r['peak_bytes'] / 2**30:.1f}" if r.get("peak_bytes") else "n/a"
    rows.append([name, r["runs"], f"{r['steps_per_s']:,.0f}",
                 f"{r['steps_per_s'] / raw:.2f}x" if raw else "", f"{r['compile_s']:.0f}", peak])
  table = common.markdown_table(
      ["config", "runs", "env steps/s (all runs)", "vs raw", "compile s", "peak GiB"], rows)
  if "sweep" in results and "cgail" in results and "wall_s" in results["sweep"]:
    table += (f"\n\n20-run sweep wall time / one C-GAIL run's: "
              f"{results['sweep']['wall_s'] / results['cgail']['wall_s']:.2f}x "
              f"({args.sweep_envs} envs per sweep run, {args.num_envs} for single runs; "
              f"{args.iterations} iterations each)")
  print(table)
  if args.save:
    path = common.save_results(f"adversarial_throughput_{args.task}",
                               f"Adversarial training throughput on {args.task}", table + "\n",
                               results, "python " + " ".join(sys.argv))
    print(f"saved {path}")


if __name__ == "__main__":
  main(tyro.cli(Args))
