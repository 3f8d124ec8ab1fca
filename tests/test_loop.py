"""The shared host loop's time limit: it stops before a chunk that would overrun."""

import types

import jax.numpy as jnp
import pytest

from cgail_jax import loop, runs


class Clock:
  def __init__(self):
    self.now = 1000.0

  def time(self):
    return self.now


@pytest.mark.parametrize("durations, max_seconds, chunks_done", [
    ([10, 10, 10, 10, 10], 25.0, 2),   # after 2 chunks (20 s) a third would end at 30 > 25
    ([10, 10, 10, 10, 10], 30.0, 3),   # 30 s exactly: the third ends on the limit
    ([40, 5, 5, 5, 5], 57.0, 1),       # the first chunk (it compiles) is all it knows
    ([40, 5, 5, 5, 5], 82.0, 5),       # then the fastest chunk times the next
    ([10, 10, 10], 0.0, 1),            # at least one chunk
    ([10, 10, 10], None, 3),
])
def test_stops_when_the_next_chunk_would_pass_max_seconds(tmp_path, monkeypatch, durations,
                                                          max_seconds, chunks_done):
  clock = Clock()
  monkeypatch.setattr(loop, "time", types.SimpleNamespace(time=clock.time))
  steps = iter(durations)

  def chunk_fn(state, key):
    clock.now += next(steps)
    return state + 1, key, {"loss": jnp.asarray(0.0)}

  run = runs.RunDir.create(tmp_path / "run", {})
  state, _, done = loop.train_loop(run, chunk_fn, jnp.asarray(0), jnp.asarray(0),
                                   start_chunk=0, num_chunks=len(durations),
                                   env_steps_per_chunk=1, max_seconds=max_seconds)
  assert done == chunks_done and int(state) == chunks_done
