"""The training step every learner implements, and the one XLA program that runs it.

A step is pure: ``step(hparams, state, key, data) -> (state, metrics)``, with ``hparams``
the traced scalars (k, learning rates, ...), ``data`` what every run shares (the expert's
demonstrations; None where a step reads none). ``Adversarial.train_step`` (GAIL, C-GAIL,
AIRL), ``BC.train_step``, ``DAgger.round_step`` and ``PPO.train_step`` (the expert's) are
steps, the last two through a one-line adapter that drops ``data``.

``make_chunk`` compiles a chunk: ``jax.jit`` of ``jax.vmap`` over the runs of a sweep (k x
alpha x seeds; the expert's PPO is one run, not vmapped) of ``jax.lax.scan`` over
``num_steps`` steps. The host loop only calls it, between its logging, evaluations and
checkpoints.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import jax


class TrainStep(Protocol):
  def __call__(self, hparams: Any, state: Any, key: jax.Array, data: Any
               ) -> tuple[Any, dict]: ...


def scan_steps(step_fn, num_steps: int):
  """``chunk(hparams, state, key) -> (state, metrics [num_steps])`` as one ``lax.scan`` of
  ``step_fn(hparams, state, key) -> (state, metrics)``, a fresh key per step."""

  def chunk(hparams, state, key):
    def body(carry, step_key):
      return step_fn(hparams, carry, step_key)
    out, metrics = jax.lax.scan(body, state, jax.random.split(key, num_steps))
    # Strongly typed, as the state came in: brax's tasks step to weakly typed floats (done,
    # reward_healthy, ...), and a chunk fed them would compile the whole program again.
    out = jax.tree.map(lambda x: x.astype(x.dtype) if jax.typeof(x).weak_type else x, out)
    return out, metrics

  return chunk


def make_chunk(step: TrainStep, num_steps: int, *, over_runs: bool = True,
               out_shardings: Any = None):
  """``num_steps`` steps of every run of a sweep as one jitted program: (hparams, state, keys
  [runs], data) -> (state, metrics [runs, num_steps]); ``data`` is shared by the runs.

  ``over_runs=False``: one run, without the runs' axis (the expert's: a vmap over one run
  changes the last bits of its matmuls, and so of every expert it trains).
  ``out_shardings`` (of the state and the metrics): the layout the chunk hands them back in,
  as the state came in, or XLA may choose another and the next chunk compile again."""
  chunk = lambda h, s, k, d: scan_steps(lambda h_, s_, k_: step(h_, s_, k_, d), num_steps)(
      h, s, k)
  if over_runs:
    chunk = jax.vmap(chunk, in_axes=(0, 0, 0, None))
  return jax.jit(chunk, **({} if out_shardings is None else {"out_shardings": out_shardings}))


def iterations_per_chunk(total_steps: int, steps_per_iteration: int, chunks: int) -> int:
  """Training iterations in each of ``chunks`` chunks: ``total_steps`` rounded up to whole
  iterations in every chunk, at least one."""
  return max(1, math.ceil(total_steps / steps_per_iteration / chunks))
