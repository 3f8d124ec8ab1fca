"""MuJoCo Playground's tasks (``--env playground:<Name>``): the adapter on a stand-in
registry (its sizes, time limit and recipe come from the task's config; its steps are the
task's own; tasks that do not fit are refused in one line), the one line when the extra is
absent, and, where ``.[playground]`` is installed, a real task through train_expert,
make_demos, ``run.py --preset smoke`` and render."""

import builtins
import dataclasses
import importlib.util
import os
import subprocess
import sys
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cgail_jax import envs
from cgail_jax.envs import external, playground
from cgail_jax.host import cli, runner
from cgail_jax.host.config import RunConfig
from test_train_expert import ROOT, load_script


@dataclasses.dataclass
class FakeState:  # Playground's State: data, not brax's pipeline_state
  data: jax.Array
  obs: jax.Array
  reward: jax.Array
  done: jax.Array
  metrics: dict
  info: dict


jax.tree_util.register_dataclass(FakeState, ["data", "obs", "reward", "done", "metrics",
                                             "info"], [])


class FakeTask:
  """x' = x + a; reward x'[0]; obs [x, 2x]."""
  action_size, observation_size, dt, mj_model = 2, 4, 0.01, "model"

  def reset(self, rng):
    x = jax.random.uniform(rng, (2,))
    return FakeState(x, jnp.concatenate([x, 2 * x]), jnp.zeros(()), jnp.zeros(()),
                     {"m": jnp.zeros(())}, {"rng": rng})

  def step(self, s, action):
    x = s.data + action
    return FakeState(x, jnp.concatenate([x, 2 * x]), x[0], jnp.zeros(()), s.metrics, s.info)


class FakeRegistry:
  ALL_ENVS = ("FakeRun", "Go1Joystick")
  dm_control_suite = SimpleNamespace(ALL_ENVS=("FakeRun",))
  mjx_env = SimpleNamespace(State=FakeState)

  def __init__(self, action_repeat=1):
    self.action_repeat, self.overrides = action_repeat, None

  def get_default_config(self, name):
    return {"episode_length": 200, "action_repeat": self.action_repeat, "impl": "warp"}

  def load(self, name, config_overrides=None):
    self.overrides = config_overrides
    return FakeTask()


def test_adapter_steps_the_task_with_its_config():
  registry = FakeRegistry()
  env = playground.load("FakeRun", registry)
  assert registry.overrides == {"impl": "jax"}  # MJX's JAX pipeline, not MuJoCo Warp
  assert (env.observation_size, env.action_size, env.episode_length, env.mj_model) == (
      4, 2, 200, "model")
  spec = external.spec_of("playground:FakeRun", env)
  assert (spec.terminates, spec.never_terminates, spec.episode_length, spec.recipe_from,
          spec.staggered_starts) == (False, True, 200, "halfcheetah", True)
  state = env.reset(jax.random.PRNGKey(0))
  x0 = np.asarray(state.pipeline_state)
  state = env.step(state, jnp.array([0.5, -0.25]))
  np.testing.assert_allclose(state.pipeline_state, x0 + [0.5, -0.25], rtol=1e-6)
  np.testing.assert_allclose(state.obs, np.concatenate([state.pipeline_state,
                                                        2 * state.pipeline_state]))
  assert float(state.reward) == pytest.approx(x0[0] + 0.5)
  # and under the trainer's wrappers: batched, time limit at the config's 200 steps
  wrapped = envs.wrap_for_training(env, spec.episode_length)
  s = wrapped.reset(jax.random.split(jax.random.PRNGKey(1), 3))
  step = jax.jit(lambda s: wrapped.step(s, jnp.zeros((3, 2))))
  for t in range(1, 201):
    s = step(s)
    assert np.all(s.info["truncation"] == (t == 200)), t
  assert np.all(s.info["steps"] == 200)


def test_action_repeat_steps_that_many_times_and_sums_the_reward():
  env = playground.load("FakeRun", FakeRegistry(action_repeat=3))
  assert env.dt == pytest.approx(0.03)
  state = env.reset(jax.random.PRNGKey(0))
  x0 = float(state.pipeline_state[0])
  state = env.step(state, jnp.array([1.0, 0.0]))
  assert float(state.pipeline_state[0]) == pytest.approx(x0 + 3)
  assert float(state.reward) == pytest.approx(3 * x0 + 1 + 2 + 3)


def test_kin_gives_the_recipe():
  assert playground.KIN["WalkerWalk"] == "walker2d" and playground.KIN["HopperHop"] == "hopper"


@pytest.mark.parametrize("name, message", [
    ("Go1Joystick", "playground:Go1Joystick is not one this trainer fits"),
    ("Nope", "playground:Nope is not a MuJoCo Playground task; those that fit: FakeRun"),
])
def test_tasks_that_do_not_fit_are_refused_in_one_line(name, message):
  with pytest.raises(envs.TaskError, match=message):
    playground.load(name, FakeRegistry())


def test_absent_extra_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
  real_import = builtins.__import__

  def no_playground(name, *args, **kwargs):
    if name.startswith("mujoco_playground"):
      raise ImportError("No module named 'mujoco_playground'")
    return real_import(name, *args, **kwargs)

  monkeypatch.setattr(builtins, "__import__", no_playground)
  code = cli.guarded(lambda: runner.run(RunConfig(env="playground:CheetahRun",
                                                  out=tmp_path / "run")))
  err = capsys.readouterr().err.strip().splitlines()
  assert code == cli.EXIT_USAGE and err == [
      "error: playground tasks need MuJoCo Playground, which is not installed (No module "
      "named 'mujoco_playground'): pip install -e \".[playground]\""]


@pytest.mark.skipif(importlib.util.find_spec("mujoco_playground") is None,
                    reason="MuJoCo Playground is not installed (pip install -e \".[playground]\")")
def test_a_playground_task_runs_expert_demos_and_run_py_smoke(tmp_path):
  task = "playground:PendulumSwingup"  # one hinge: the smallest compile of the suite
  train_expert, make_demos = load_script(), load_script("experiments/make_demos.py",
                                                        "make_demos")
  expert, npz = tmp_path / "expert", tmp_path / "pendulum.npz"
  assert cli.guarded(lambda: train_expert.main(train_expert.Args(
      env=task, num_envs=8, total_steps=640, chunks=1, eval_episodes=2,
      out=tmp_path / "expert_run", save_expert=expert))) == 0
  assert cli.guarded(lambda: make_demos.main(make_demos.Args(
      env=task, episodes=2, random_episodes=50, expert_dir=expert, out=npz))) == 0
  done = subprocess.run(
      [sys.executable, str(ROOT / "experiments" / "run.py"), "--env", task, "--preset",
       "smoke", "--demos", str(npz), "--chunks", "1", "--eval-episodes", "2", "--out",
       str(tmp_path / "run")], capture_output=True, text=True, timeout=600,
      env={**os.environ, "PYTHONPATH": os.pathsep.join(  # this checkout's package
          [str(ROOT), os.environ.get("PYTHONPATH", "")])})
  assert done.returncode == 0, done.stderr[-2000:]
  assert "its recipes are halfcheetah's (the rule: it never terminates)" in done.stderr
  assert (tmp_path / "run" / "eval.json").is_file()
  from cgail_jax import render
  try:
    render.check_gl()
  except render.RenderError as e:
    pytest.skip(f"no offscreen OpenGL here: {e}")
  render_script = load_script("experiments/render.py", "render_script")
  out = tmp_path / "render"
  assert render_script.guarded(render_script.Config(
      expert=expert, out=out, mp4=False, max_steps=20, width=64, height=48)) == 0
  assert (out / "rollout_strip.png").is_file()
