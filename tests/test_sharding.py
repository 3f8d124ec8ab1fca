"""A sweep sharded over 4 (fake CPU) devices equals the unsharded sweep, run by run, and
its state is laid out over the 4 devices. XLA's device count is fixed when jax starts, so
this runs in a subprocess with --xla_force_host_platform_device_count=4."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

SCRIPT = r'''
import json, sys
from pathlib import Path
import jax, jax.numpy as jnp, numpy as np
assert len(jax.devices()) == 4, jax.devices()
from cgail_jax import envs, runner, sharding
from cgail_jax.config import RunConfig
from cgail_jax.envs.probe import PointMass
from cgail_jax.ppo import PPO, PPOConfig, PPOHParams, scan_steps

out = Path(sys.argv[1])
result = {}
# 1. run.py's path: 3 runs (padded to 4 on 4 devices) against the same 3 runs on 1 device.
for devices in (1, 4):
  cfg = RunConfig(env="pointmass", algo="cgail", k="0,1,10", seeds=1, chunks=1,
                  total_steps=20480, eval_episodes=8, devices=devices,
                  out=out / f"d{devices}", force=True)
  path = runner.run(cfg)
  result[f"returns_{devices}"] = [r["return_mean"] for r in
                                  json.loads((path / "eval.json").read_text())["runs"]]

# 2. the layout: a 4-seed PPO sweep, sharded, keeps every state leaf spread over 4 devices.
raw = PointMass()
ppo = PPO.create(PPOConfig(num_envs=16, unroll_length=5, num_unrolls=2, num_minibatches=2,
                           num_epochs=1, policy_hidden=(16,), value_hidden=(16,)),
                 envs.wrap_for_training(raw, 50), 2)
keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(4))
hp = jax.vmap(lambda _: PPOHParams().as_arrays())(jnp.arange(4))
state = jax.vmap(lambda k: ppo.init(k, 2))(keys)
chunk = jax.jit(jax.vmap(scan_steps(ppo.train_step, 2)))
plain, _ = chunk(hp, state, keys)
mesh = sharding.make_mesh(4)
spread, _ = chunk(sharding.put(hp, sharding.over_runs(mesh)),
                  sharding.place_state(state, mesh, 4), sharding.put(keys, sharding.over_runs(mesh)))
leaves = jax.tree.leaves(spread)
result["devices_per_leaf"] = sorted({len(x.sharding.device_set) for x in leaves})
result["max_param_diff"] = float(max(jnp.max(jnp.abs(a - b)) for a, b in
                                     zip(jax.tree.leaves(plain.params), jax.tree.leaves(spread.params))))
# 3. one run on 4 devices: its environments are split, parameters replicated
one = sharding.place_state(jax.tree.map(lambda x: x[:1], state), mesh, 1)
result["env_leaf_devices"] = len(jax.tree.leaves(one.env_state)[0].sharding.device_set)
print("RESULT " + json.dumps(result))
'''


def test_sharded_sweep_equals_unsharded_and_spans_four_devices(tmp_path):
  flags = os.environ.get("XLA_FLAGS", "")  # conftest's cheap-compile flags, kept
  env = dict(os.environ, XLA_FLAGS=f"{flags} --xla_force_host_platform_device_count=4",
             JAX_PLATFORMS="cpu", PYTHONPATH=str(ROOT))
  proc = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path)], capture_output=True,
                        text=True, env=env, cwd=tmp_path, timeout=600)
  assert proc.returncode == 0, proc.stderr[-3000:]
  line = [l for l in proc.stdout.splitlines() if l.startswith("RESULT ")][-1]
  result = json.loads(line[len("RESULT "):])
  one, four = result["returns_1"], result["returns_4"]
  assert len(one) == len(four) == 3  # the padding run is dropped
  for a, b in zip(one, four):
    assert abs(a - b) <= 1e-3 * max(1.0, abs(a)), (one, four)
  assert result["devices_per_leaf"] == [4]
  assert result["max_param_diff"] < 1e-4
  assert result["env_leaf_devices"] == 4


def test_one_run_whose_envs_do_not_divide_over_the_devices_is_refused():
  from cgail_jax import sharding
  with pytest.raises(ValueError, match="--num-envs 6 must be a multiple of 4"):
    sharding.check_env_split(1, 6, 4)
  sharding.check_env_split(1, 8, 4)   # divides
  sharding.check_env_split(3, 6, 4)   # a sweep splits runs, not environments
  sharding.check_env_split(1, 6, 1)   # one device
