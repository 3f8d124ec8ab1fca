"""A user's pure-JAX task whose state goes NaN on a schedule it knows, named
``tests.nonfinite_env:make`` (and its variants) by ``tests/test_nonfinite.py``.

A point in the plane moved by its action (x' = x + 0.1 a, reward 1 - |x'|^2), which never
ends an episode before its time limit of ``EPISODE_LENGTH`` steps. Its episode's step
``PERIOD`` goes NaN (observation, reward and state): in training every episode's (the env
sees the automatic reset's keys in ``state.info``), so each training env meets one every
``PERIOD`` steps; in evaluation and demos only the episodes that start with x[0] > 0, about
half of them.
"""

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State

PERIOD = 7
EPISODE_LENGTH = 20


class Flaky(Env):
  episode_length = EPISODE_LENGTH
  terminates = False
  recipe_from = "pointmass"  # its CPU-sized recipes

  def __init__(self, always: bool = False, leaves_box: bool = False):
    self._always = always  # every episode goes NaN, in evaluation too
    self._leaves_box = leaves_box  # it also ends an episode when |x| > 2 (a termination)

  @property
  def observation_size(self) -> int:
    return 2

  @property
  def action_size(self) -> int:
    return 2

  @property
  def backend(self) -> str:
    return "jax"

  def reset(self, rng) -> State:
    x = jax.random.uniform(rng, (2,), minval=-1.0, maxval=1.0)
    zero = jnp.zeros(())
    return State(pipeline_state={"x": x, "x0": x, "t": zero}, obs=x, reward=zero, done=zero,
                 metrics={})

  def step(self, state: State, action) -> State:
    ps = state.pipeline_state
    t = ps["t"] + 1.0
    unlucky = True if self._always or "first_obs" in state.info else ps["x0"][0] > 0
    x = ps["x"] + 0.1 * jnp.clip(action, -1.0, 1.0)
    x = jnp.where(jnp.logical_and(t == PERIOD, unlucky), jnp.nan, x)
    done = (jnp.any(jnp.abs(x) > 2.0) if self._leaves_box else jnp.zeros((), bool))
    return state.replace(pipeline_state=dict(ps, x=x, t=t), obs=x,
                         reward=1.0 - jnp.sum(x * x), done=done.astype(jnp.float32))


def nonfinite_steps(num_envs: int, steps_before: int, steps_after: int) -> int:
  """The training steps that go NaN while each of ``num_envs`` envs takes its steps
  ``steps_before + 1 .. steps_after`` (every episode lasts ``PERIOD`` steps)."""
  return num_envs * (steps_after // PERIOD - steps_before // PERIOD)


def make():
  return Flaky()


def make_always():
  """Every episode goes NaN at its step PERIOD, in evaluation and demos too."""
  return Flaky(always=True)


def make_terminating():
  """It may end an episode (leaving the box), so it has a fixed-horizon variant."""
  env = Flaky(leaves_box=True)
  env.terminates = True
  return env
