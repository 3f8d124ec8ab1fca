"""A small pure-JAX task with a known optimal policy, for CPU tests and smoke runs.

``PointMass``: a point in [-bound, bound]^d moved by its action (velocity control),
x' = x + max_step * a with a in [-1, 1]^d; reward 1 - |x'|^2 per step; the episode
terminates when the point leaves the box. The optimal policy heads straight for the
origin: a = clip(-x / max_step). It follows brax's ``Env`` interface, so the same
wrappers, PPO and trainers run on it as on the MJX tasks.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State


class PointMass(Env):

  def __init__(self, dim: int = 2, max_step: float = 0.1, bound: float = 2.0,
               init_range: float = 1.0):
    self._dim = dim
    self._max_step = max_step
    self._bound = bound
    self._init_range = init_range

  @property
  def observation_size(self) -> int:
    return self._dim

  @property
  def action_size(self) -> int:
    return self._dim

  @property
  def backend(self) -> str:
    return "jax"

  @property
  def dt(self) -> float:
    return 1.0

  def expert_action(self, obs):
    """The optimal action for observations float32 [..., dim]."""
    return jnp.clip(-obs / self._max_step, -1.0, 1.0)

  def reset(self, rng) -> State:
    x = jax.random.uniform(rng, (self._dim,), minval=-self._init_range,
                           maxval=self._init_range)
    zero = jnp.zeros(())
    return State(pipeline_state=x, obs=x, reward=zero, done=zero, metrics={})

  def step(self, state: State, action) -> State:
    x = state.pipeline_state + self._max_step * jnp.clip(action, -1.0, 1.0)
    reward = 1.0 - jnp.sum(x * x)
    done = jnp.any(jnp.abs(x) > self._bound).astype(jnp.float32)
    return state.replace(pipeline_state=x, obs=x, reward=reward, done=done)
