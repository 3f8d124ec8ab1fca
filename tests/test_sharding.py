"""A sweep sharded over 4 (fake CPU) devices equals the unsharded sweep, run by run, and
its state is laid out over the 4 devices; the same sweep run by two processes of two
devices each (``--distributed``, as on two hosts) gives the same results as on one device,
process 0 alone writes the run directory, both resume from it, and each builds an MJX task
on its own devices and jits its model. XLA's device count is fixed when jax starts, so these
run in subprocesses with --xla_force_host_platform_device_count."""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent

# The sweep SCRIPT's one-process reference and HOST's two processes both run, spelled once.
# Two PPO iterations of 1280 steps: the programs differ in float order (1 device or 4, one
# process or two, the core count), and training grows that; at 16 iterations on one core a
# resumed return was 0.65% off (2026-12-17), at 2 the runs' parameters agree to ~5e-6 and
# their returns to ~2e-5.
SWEEP = ('env="pointmass", algo="cgail", k="0,1,10", seeds=1, chunks=1, total_steps=2560, '
         'eval_episodes=8')

SCRIPT = r'''
import json, sys
from pathlib import Path
import jax, jax.numpy as jnp, numpy as np
assert len(jax.devices()) == 4, jax.devices()
from cgail_jax import envs
from cgail_jax.host import runner, sharding
from cgail_jax.host.config import RunConfig
from cgail_jax.envs.probe import PointMass
from cgail_jax.ppo import PPO, PPOConfig, PPOHParams
from cgail_jax.step import scan_steps

out = Path(sys.argv[1])
result = {}
# 1. run.py's path on 1 device: the reference of the 4-device run HOST's two processes make
# (the same 3 runs, padded to 4; run.py's path over 4 devices of one process is the same
# code less the gathering, checked there).
cfg = RunConfig(@SWEEP@, devices=1, out=out / "d1", force=True)
path = runner.run(cfg)
result["returns_1"] = [r["return_mean"] for r in
                       json.loads((path / "eval.json").read_text())["runs"]]
# resumed when done, it evaluates its checkpoint again, on the next evaluation's episodes
runner.run(RunConfig(env="pointmass", resume=path))
result["resumed_1"] = [r["return_mean"] for r in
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
'''.replace("@SWEEP@", SWEEP)


# One process of a two-process run (argv: process id, coordinator port, run directory).
HOST = r'''
import json, sys
from pathlib import Path
import jax
from cgail_jax.host import runner
from cgail_jax.host.config import RunConfig
pid, port, out = int(sys.argv[1]), sys.argv[2], Path(sys.argv[3])
cluster = dict(distributed=True, coordinator_address=f"localhost:{port}", num_processes=2,
               process_id=pid)
cfg = RunConfig(@SWEEP@, out=out, force=True, **cluster)
runner.run(cfg)
first = json.loads((out / "eval.json").read_text())["runs"] if pid == 0 else None
# --resume of the finished run: both processes restore its checkpoint and evaluate it again
runner.run(RunConfig(env="pointmass", resume=out, **cluster))
# an MJX task, built in every process, and a jit over its model: forward kinematics, not
# the whole reset (mjx.forward), which costs seconds more to trace and compile
import numpy as np
from mujoco import mjx
from cgail_jax import envs
sys_ = envs.make("swimmer").sys
user = envs.make("tests.user_env:make").sys  # a user's own MJX env (--env module:factory)
arrays = [x for s in (sys_, user) for x in jax.tree_util.tree_leaves(s)
          if isinstance(x, jax.Array)]
xpos = jax.jit(lambda: mjx.kinematics(sys_, mjx.make_data(sys_)).xpos)()
user_xpos = jax.jit(lambda: mjx.kinematics(user, mjx.make_data(user)).xpos)()
print("RESULT " + json.dumps({"processes": jax.process_count(), "devices": len(jax.devices()),
                              "local": jax.local_device_count(), "first_runs": first,
                              "arrays": len(arrays),
                              "addressable": sum(x.is_fully_addressable for x in arrays),
                              "xpos": np.asarray(xpos).tolist(),
                              "user_xpos": np.asarray(user_xpos).tolist()}))
'''.replace("@SWEEP@", SWEEP)


def _env(devices: int) -> dict:
  flags = os.environ.get("XLA_FLAGS", "")  # conftest's cheap-compile flags, kept
  return dict(os.environ, XLA_FLAGS=f"{flags} --xla_force_host_platform_device_count={devices}",
              JAX_PLATFORMS="cpu", PYTHONPATH=str(ROOT))


def _result(stdout: str) -> dict:
  line = [l for l in stdout.splitlines() if l.startswith("RESULT ")][-1]
  return json.loads(line[len("RESULT "):])


def _two_processes(script: str, cwd: Path, devices: int, *args: str) -> list[tuple]:
  """(stdout, stderr) of ``script`` run as processes 0 and 1 of a two-process run, each
  with ``devices`` CPU devices; argv: process id, coordinator port, ``args``."""
  with socket.socket() as s:  # a free port for the coordinator
    s.bind(("localhost", 0))
    port = s.getsockname()[1]
  procs = [subprocess.Popen([sys.executable, "-c", script, str(pid), str(port), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env(devices), cwd=cwd) for pid in (0, 1)]
  try:
    outputs = [p.communicate(timeout=600) for p in procs]
  finally:
    for p in procs:
      p.kill()
  for p, (_, err) in zip(procs, outputs):
    assert p.returncode == 0, err[-3000:]
  return outputs


@pytest.fixture(scope="module")
def one_host(tmp_path_factory):
  """SCRIPT's results: the run.py sweep on 1 device (and its resume), the 4-device layouts."""
  tmp = tmp_path_factory.mktemp("sharding")
  proc = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp)], capture_output=True,
                        text=True, env=_env(4), cwd=tmp, timeout=600)
  assert proc.returncode == 0, proc.stderr[-3000:]
  return _result(proc.stdout)


def test_sharded_sweep_equals_unsharded_and_spans_four_devices(one_host):
  result = one_host
  assert result["devices_per_leaf"] == [4]
  assert result["max_param_diff"] < 1e-4
  assert result["env_leaf_devices"] == 4


def test_two_processes_of_two_devices_run_the_sweep_as_one_does_and_jit_mjx(one_host,
                                                                         tmp_path):
  out = tmp_path / "run"
  outputs = _two_processes(HOST, tmp_path, 2, str(out))
  results = [_result(stdout) for stdout, _ in outputs]
  for r in results:
    assert {k: r[k] for k in ("processes", "devices", "local")} == {
        "processes": 2, "devices": 4, "local": 2}
  # process 0 alone prints the results and writes the run directory
  assert "pointmass cgail k=10 seed=0" in outputs[0][0]
  assert "pointmass cgail" not in outputs[1][0]
  report = json.loads((out / "eval.json").read_text())
  assert report["device"] == "4x cpu (cpu) over 2 processes"
  rows = (out / "metrics.csv").read_text().splitlines()
  assert len(rows) == 2 and rows[0].startswith("env_steps,"), rows[:3]  # a header, 1 chunk
  assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["chunk_000001"]
  two_hosts = [r["return_mean"] for r in results[0]["first_runs"]]
  resumed = [r["return_mean"] for r in report["runs"]]  # eval.json's last writer: the resume
  assert len(two_hosts) == len(one_host["returns_1"]) == 3  # the padding run is dropped
  for one, two in ((one_host["returns_1"], two_hosts), (one_host["resumed_1"], resumed)):
    for a, b in zip(one, two):
      assert abs(a - b) <= 1e-3 * max(1.0, abs(a)), (one, two)
  # Every process builds a built-in MJX task and a user's and jits both (docs/known-problems.md:
  # an MJX model on another process's device).
  for r in results:
    assert r["arrays"] > 0 and r["addressable"] == r["arrays"], r
    assert np.shape(r["xpos"]) == (4, 3) and np.all(np.abs(r["xpos"]) < 1e3)  # 4 bodies' places
    assert np.shape(r["user_xpos"]) == (2, 3) and np.all(np.isfinite(r["user_xpos"]))
  assert results[0]["xpos"] == results[1]["xpos"]


def test_one_run_whose_envs_do_not_divide_over_the_devices_is_refused():
  from cgail_jax.host import sharding
  with pytest.raises(ValueError, match="--num-envs 6 must be a multiple of 4"):
    sharding.check_env_split(1, 6, 4)
  sharding.check_env_split(1, 8, 4)   # divides
  sharding.check_env_split(3, 6, 4)   # a sweep splits runs, not environments
  sharding.check_env_split(1, 6, 1)   # one device


def test_cluster_flags_are_checked_before_jax_distributed_starts():
  from cgail_jax.host import sharding
  from cgail_jax.host.config import RunConfig
  with pytest.raises(ValueError, match="go together"):
    sharding.initialize("localhost:1234", None, 0)
  with pytest.raises(ValueError, match=r"--process-id 2: must be in \[0, 2\)"):
    sharding.initialize("localhost:1234", 2, 2)
  with pytest.raises(ValueError, match="need --distributed"):
    RunConfig(env="pointmass", num_processes=2).validate()
