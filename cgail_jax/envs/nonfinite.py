"""Env steps that go non-finite (NaN or inf): MJX can return such states on some models under
some actions. ``NonFiniteGuard`` ends the episode at such a step and marks it, so training
masks its values out and evaluation scores it as a termination, instead of the NaN reaching
the networks (or MJX stepping non-finite states, many times slower than finite ones).

``envs.make`` puts the guard around every task, outside ``external.NoTermination``, so a
fixed-horizon episode ends there too. A step is non-finite when its observation, reward or
physics state is: MuJoCo's ``qpos`` and ``qvel`` (brax's ``q`` and ``qd``), from which the
rest of an MJX state is computed, or every float of a pure-JAX task's state. On a finite
step the guard hands the step on unchanged.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import State, Wrapper

INFO_KEY = "nonfinite"  # state.info's float32 [...]: 1 where this step was not finite
METRIC = "env/nonfinite_resets"  # training's count of them, summed over a chunk
# Physics fields every other part of a state follows from: mjx.Data's, then brax's.
PHYSICS_FIELDS = (("qpos", "qvel"), ("q", "qd"))


def physics_leaves(pipeline_state) -> list:
  """The arrays of ``pipeline_state`` the guard checks (``PHYSICS_FIELDS``, else every
  float leaf)."""
  for fields in PHYSICS_FIELDS:
    if all(hasattr(pipeline_state, f) for f in fields):
      return [getattr(pipeline_state, f) for f in fields]
  return [x for x in jax.tree.leaves(pipeline_state)
          if jnp.issubdtype(jnp.result_type(x), jnp.inexact)]


def is_finite(state: State) -> jnp.ndarray:
  """Whether an unbatched state's observation, reward and physics are all finite, bool []."""
  parts = [state.obs, state.reward, *physics_leaves(state.pipeline_state)]
  return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in parts]))


class NonFiniteGuard(Wrapper):
  """An unbatched env whose non-finite steps end the episode (``done`` 1, reward 0) with the
  step before's observation, physics, metrics and info in place of the step's own, and
  ``info[INFO_KEY]`` 1; ``EpisodeWrapper`` then counts it as an end that is not a
  truncation, and the trainers tell it from a termination by ``INFO_KEY``."""

  def reset(self, rng) -> State:
    state = self.env.reset(rng)
    state.info[INFO_KEY] = jnp.zeros(())
    return state

  def step(self, state: State, action) -> State:
    new = self.env.step(state, action)
    bad = jnp.logical_not(is_finite(new))
    # jnp.where, not a product with a mask: NaN * 0 is NaN
    kept = jax.tree.map(lambda old, x: jnp.where(bad, old, x), state, new)
    kept.info[INFO_KEY] = bad.astype(jnp.float32)
    return kept.replace(reward=jnp.where(bad, jnp.zeros_like(new.reward), new.reward),
                        done=jnp.where(bad, jnp.ones_like(new.done), new.done))


def flag(info: dict):
  """``info[INFO_KEY]`` of a guarded env's state (float32 [...]), None for an env without
  the guard (every step then counts as finite, and nothing is masked)."""
  return info.get(INFO_KEY)


def finite_mask(traj):
  """bool [...] of a ``Transition``'s leaves: True where its step was finite; None for a
  rollout of an env without the guard (every step counts as finite)."""
  return None if traj.nonfinite is None else traj.nonfinite < 0.5
