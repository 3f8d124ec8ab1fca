"""The five MJX tasks: sizes, finite steps under jit, swimmer physics and reward, errors.

Compiling an MJX task costs ~20 s on a CPU, so each task compiles once (reset and one
step in one jitted function) with two environments.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from cgail_jax import envs
from cgail_jax.envs.probe import PointMass
from cgail_jax.envs.swimmer import MJXSwimmer

BATCH = 2


@pytest.fixture(scope="module")
def stepped():
  """Per task: (obs after reset, obs/reward/done/truncation after one step)."""
  results = {}
  for name in envs.TASKS:
    env = envs.wrap_for_training(envs.make(name))

    @jax.jit
    def run(key, env=env, name=name):
      state = env.reset(jax.random.split(key, BATCH))
      first = state.obs
      action = jax.random.uniform(key, (BATCH, env.action_size), minval=-1, maxval=1)
      q0 = state.pipeline_state.q if name != "pointmass" else state.pipeline_state
      state = env.step(state, action)
      q1 = state.pipeline_state.q if name != "pointmass" else state.pipeline_state
      return (first, state.obs, state.reward, state.done, state.info["truncation"],
              q0, q1, action, state.pipeline_state.qd if name == "swimmer" else q1)

    results[name] = jax.device_get(run(jax.random.PRNGKey(0)))
  return results


@pytest.mark.parametrize("name", sorted(envs.TASKS))
def test_task_resets_and_steps_with_documented_sizes(stepped, name):
  first, obs, reward, done, truncation = stepped[name][:5]
  spec = envs.TASKS[name]
  assert first.shape == (BATCH, spec.observation_size)
  assert obs.shape == (BATCH, spec.observation_size)
  assert reward.shape == done.shape == truncation.shape == (BATCH,)
  for x in (first, obs, reward):
    assert np.all(np.isfinite(x))
  assert not np.any(truncation)  # one step is far from the 1000-step limit


def test_unknown_task_is_one_line_listing_valid_names():
  with pytest.raises(envs.UnknownTaskError) as e:
    envs.make("humanoidx")
  message = str(e.value)
  assert "\n" not in message and "humanoidx" in message
  for name in envs.TASKS:
    assert name in message


def test_fixed_horizon_turns_off_termination_only_where_a_task_terminates():
  for name, spec in envs.TASKS.items():
    if not spec.mjx or name == "swimmer":
      continue
    standard, fixed = envs.make(name), envs.make(name, fixed_horizon=True)
    if spec.terminates:
      assert standard._terminate_when_unhealthy and not fixed._terminate_when_unhealthy
    else:
      assert not hasattr(fixed, "_terminate_when_unhealthy")


def test_the_fall_flag_is_the_missing_healthy_bonus():
  """brax at the fixed horizon pays its healthy bonus times is_healthy (``HEALTHY_METRIC``);
  a stand-in env pays it while |x| < 1, pushed from 0.6 by 0.3 a step."""
  from brax.envs.base import State

  class Bonus(PointMass):
    _healthy_reward = 5.0

    def step(self, state, action):
      state = super().step(state, action)
      healthy = jnp.all(jnp.abs(state.obs) < 1.0)
      return state.replace(done=0.0, metrics={"reward_healthy": self._healthy_reward * healthy})

  env = envs.HealthFlag(Bonus(dim=1, max_step=0.3), "reward_healthy")
  state = env.reset(jax.random.PRNGKey(0))
  state = state.replace(pipeline_state=jnp.array([0.6]), obs=jnp.array([0.6]))
  assert isinstance(state, State) and float(state.info[envs.UNHEALTHY]) == 0.0
  flags = []
  for _ in range(3):  # x = 0.9, 1.2, 1.5
    state = env.step(state, jnp.ones(1))
    flags.append(float(state.info[envs.UNHEALTHY]))
    assert state.done.dtype == state.reward.dtype and not state.done.weak_type
  assert flags == [0.0, 1.0, 1.0]


@pytest.mark.parametrize("name", [n for n, s in envs.TASKS.items() if s.terminates])
def test_every_terminating_task_flags_its_falls_at_the_fixed_horizon(name):
  # traced, not compiled: the flag's metric exists and has the reward's shape
  env = envs.make(name, fixed_horizon=True)
  # the reset's state and the step's from one trace (an MJX reset costs a second to trace)
  reset_then_step = lambda s: (s, env.step(s, jnp.zeros(env.action_size)))
  first, state = jax.eval_shape(lambda k: reset_then_step(env.reset(k)), jax.random.PRNGKey(0))
  assert state.info[envs.UNHEALTHY].shape == state.reward.shape == ()
  # typed as the reset's done (not weakly), so a chunk returns the state type it took
  assert (state.done.dtype, state.done.weak_type) == (first.done.dtype, False)


def test_fixed_horizon_and_reward_normalization_default_on_for_airl_only():
  from cgail_jax.host.config import RunConfig
  from cgail_jax.host.settings import resolve
  s = lambda **kw: resolve(RunConfig(**kw))
  assert s(algo="airl").fixed_horizon
  for algo in ("gail", "cgail", "dagger"):
    assert not s(algo=algo).fixed_horizon
  assert s(algo="gail", fixed_horizon=True).fixed_horizon
  assert not s(algo="airl", fixed_horizon=False).fixed_horizon
  assert s(algo="airl").normalize_reward
  assert not s(algo="cgail").normalize_reward
  assert s(algo="cgail", normalize_reward=True).normalize_reward


def test_time_limit_truncates_and_keeps_final_observation():
  from cgail_jax.envs.probe import PointMass
  env = envs.wrap_for_training(PointMass(init_range=0.0), episode_length=3)
  state = env.reset(jax.random.split(jax.random.PRNGKey(0), 1))
  for t in range(3):
    state = env.step(state, jnp.ones((1, 2)))
  # After the 3rd step: done by truncation, not termination; final_obs is the pre-reset
  # point (3 x 0.1 per axis) while obs is already the reset state (the origin).
  assert float(state.done[0]) == 1.0 and float(state.info["truncation"][0]) == 1.0
  np.testing.assert_allclose(state.info["final_obs"][0], [0.3, 0.3], atol=1e-6)
  np.testing.assert_allclose(state.obs[0], [0.0, 0.0], atol=1e-6)


def test_termination_is_not_truncation():
  from cgail_jax.envs.probe import PointMass
  env = envs.wrap_for_training(PointMass(bound=0.15, init_range=0.0), episode_length=100)
  state = env.reset(jax.random.split(jax.random.PRNGKey(0), 1))
  state = env.step(state, jnp.ones((1, 2)))
  assert float(state.done[0]) == 0.0
  state = env.step(state, jnp.ones((1, 2)))  # 0.2 > bound
  assert float(state.done[0]) == 1.0 and float(state.info["truncation"][0]) == 0.0


@pytest.fixture(scope="module")
def swimmer_model():
  return MJXSwimmer().sys.mj_model


def test_swimmer_viscosity_matches_mujoco_c(swimmer_model):
  """MJX tracks C MuJoCo with the swimmer's fluid (density and viscosity); the same steps
  without the fluid end measurably elsewhere, so the fluid is really being simulated."""
  m = swimmer_model
  assert m.opt.viscosity > 0 and m.opt.density > 0
  d = mujoco.MjData(m)
  d.qvel[:] = [0.3, -0.2, 0.5, -0.4, 0.2]
  mx = mjx.put_model(m)
  dx = mjx.put_data(m, d)
  ctrl = np.array([0.7, -0.5])
  d.ctrl[:] = ctrl
  dx = dx.replace(ctrl=jnp.asarray(ctrl))
  step = jax.jit(lambda dx: jax.lax.fori_loop(0, 40, lambda _, x: mjx.step(mx, x), dx))
  dx = step(dx)
  for _ in range(40):
    mujoco.mj_step(m, d)
  np.testing.assert_allclose(np.asarray(dx.qpos), d.qpos, atol=2e-4)
  # the same 40 steps in vacuum end somewhere measurably different
  d0 = mujoco.MjData(m)
  d0.qvel[:] = [0.3, -0.2, 0.5, -0.4, 0.2]
  d0.ctrl[:] = ctrl
  fluid = (m.opt.viscosity, m.opt.density)
  m.opt.viscosity, m.opt.density = 0.0, 0.0
  try:
    for _ in range(40):
      mujoco.mj_step(m, d0)
  finally:
    m.opt.viscosity, m.opt.density = fluid
  assert np.max(np.abs(d0.qpos - d.qpos)) > 1e-2


def test_swimmer_reward_is_forward_velocity_minus_control_cost(stepped):
  _, obs, reward, _, _, q0, q1, action, qd = stepped["swimmer"]
  dt = MJXSwimmer().dt
  expected = (q1[:, 0] - q0[:, 0]) / dt - 1e-4 * np.sum(action**2, axis=-1)
  np.testing.assert_allclose(reward, expected, rtol=1e-4, atol=1e-6)
  np.testing.assert_allclose(obs[:, :3], q1[:, 2:], atol=1e-6)  # angles, not the sliders
  np.testing.assert_allclose(obs[:, 3:], qd, atol=1e-6)


def test_run_dirs_record_the_solver_settings_they_train_under():
  from cgail_jax.host import records
  assert records.solver_record("walker2d") == envs.solver_lib.TUNED["walker2d"].as_dict()
  assert records.solver_record("walker2d") == {"solver": "newton", "iterations": 4,
                                               "ls_iterations": 4}
  assert records.solver_record("pointmass") is None
