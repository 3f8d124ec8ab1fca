"""The shared host loop: its time limit (it stops before a chunk that would overrun, keeping
the work after it in the limit too), its warning after a chunk whose env steps were not all
finite, and its wall clock, which a resumed run continues."""

import types

import jax.numpy as jnp
import pytest

from cgail_jax.envs import nonfinite
from cgail_jax.host import loop, rundir


class Clock:
  def __init__(self):
    self.now = 1000.0

  def time(self):
    return self.now


@pytest.mark.parametrize("durations, max_seconds, setup, chunks_done", [
    ([10, 10, 10, 10, 10], 25.0, None, 2),  # after 2 chunks (20 s) a third would end at 30
    ([10, 10, 10, 10, 10], 30.0, None, 3),  # 30 s exactly: the third ends on the limit
    ([40, 5, 5, 5, 5], 57.0, None, 1),      # the first chunk (it compiles) is all it knows
    ([40, 5, 5, 5, 5], 82.0, None, 5),      # then the fastest chunk times the next
    ([10, 10, 10], 0.0, None, 1),           # at least one chunk
    ([10, 10, 10], None, None, 3),
    ([10, 10, 10, 10, 10], 30.0, 8.0, 2),   # the caller's 8 s of set-up count: 28 + 10 > 30
    ([10, 10, 10], 5.0, 8.0, 1),            # set-up alone past the limit: still one chunk
])
def test_stops_when_the_next_chunk_would_pass_max_seconds(tmp_path, monkeypatch, durations,
                                                          max_seconds, setup, chunks_done):
  clock = Clock()
  monkeypatch.setattr(loop, "time", types.SimpleNamespace(time=clock.time))
  steps = iter(durations)

  def chunk_fn(state, key):
    clock.now += next(steps)
    return state + 1, key, {"loss": jnp.asarray(0.0)}

  run = rundir.RunDir.create(tmp_path / "run", {})
  started = None if setup is None else clock.now - setup
  state, _, done = loop.train_loop(run, chunk_fn, jnp.asarray(0), jnp.asarray(0),
                                   start_chunk=0, num_chunks=len(durations),
                                   env_steps_per_chunk=1, max_seconds=max_seconds,
                                   started=started)
  assert done == chunks_done and int(state) == chunks_done


def ten_second_chunks(monkeypatch):
  """(the loop's clock, a chunk function that moves it on 10 s a call)."""
  clock = Clock()
  monkeypatch.setattr(loop, "time", types.SimpleNamespace(time=clock.time))

  def chunk_fn(state, key):
    clock.now += 10
    return state + 1, key, {"loss": jnp.asarray(0.0)}

  return clock, chunk_fn


@pytest.mark.parametrize("reserve, chunks_done", [(0.0, 4), (12.0, 3), (40.0, 1)])
def test_the_work_after_the_loop_is_kept_free_of_chunks(tmp_path, monkeypatch, reserve,
                                                        chunks_done):
  # 10 s chunks and 45 s: four chunks, a fifth would end at 50; with 12 s of work after the
  # loop (a final evaluation) three, so the process ends at 42; at least one, as ever
  _, chunk_fn = ten_second_chunks(monkeypatch)
  run = rundir.RunDir.create(tmp_path / "run", {})
  _, _, done = loop.train_loop(run, chunk_fn, jnp.asarray(0), jnp.asarray(0), start_chunk=0,
                               num_chunks=5, env_steps_per_chunk=1, max_seconds=45.0,
                               reserve=lambda: reserve)
  assert done == chunks_done


def test_a_chunk_with_nonfinite_env_steps_warns_once_naming_the_task(tmp_path, capsys):
  counts = iter([0.0, 3.0, 0.0, 2.0])

  def chunk_fn(state, key):
    return state + 1, key, {nonfinite.METRIC: jnp.asarray([next(counts), 0.0])}

  run = rundir.RunDir.create(tmp_path / "run", {})
  loop.train_loop(run, chunk_fn, jnp.asarray(0), jnp.asarray(0), start_chunk=0, num_chunks=4,
                  env_steps_per_chunk=10, task="my_env:make")
  warnings = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
  assert warnings == [loop.nonfinite_warning("my_env:make", 3, 2, 20, 3),
                      loop.nonfinite_warning("my_env:make", 2, 4, 40, 5)]
  assert rundir.read_metrics(run.path)[nonfinite.METRIC] == [0, 3, 0, 2]  # summed, per chunk


def test_wall_clock_counts_on_after_resume_but_the_budget_is_per_session(tmp_path,
                                                                        monkeypatch):
  clock, chunk_fn = ten_second_chunks(monkeypatch)
  run = rundir.RunDir.create(tmp_path / "run", {})
  session = lambda start, max_seconds: loop.train_loop(
      run, chunk_fn, jnp.asarray(start), jnp.asarray(0), start_chunk=start, num_chunks=5,
      env_steps_per_chunk=1, max_seconds=max_seconds)[2]
  assert session(0, 15.0) == 1
  clock.now += 500  # the run sits stopped between sessions
  # 25 s of this session's: two chunks (a cumulative clock, 10 s in already, would stop at one)
  assert session(1, 25.0) == 3
  assert session(3, None) == 5
  assert rundir.read_metrics(run.path)["time/wall_s"] == [10, 20, 30, 40, 50]


def test_wall_clock_counts_on_from_a_column_that_restarted(tmp_path, monkeypatch):
  clock = Clock()
  monkeypatch.setattr(loop, "time", types.SimpleNamespace(time=clock.time))
  run = rundir.RunDir.create(tmp_path / "run", {})
  (run.path / "metrics.csv").write_text("env_steps,time/wall_s\n1,5\n2,10\n3,2\n")

  def chunk_fn(state, key):
    clock.now += 10
    return state + 1, key, {"loss": jnp.asarray(0.0)}

  loop.train_loop(run, chunk_fn, jnp.asarray(3), jnp.asarray(0), start_chunk=3, num_chunks=4,
                  env_steps_per_chunk=1)
  assert rundir.read_metrics(run.path)["time/wall_s"] == [5, 10, 2, 22]  # 10 + 2 + 10


def test_a_resumed_log_appends_under_its_header_quoted_names_and_all(tmp_path):
  # per-run names hold commas ("eval/return[k=0,seed=1]"), so the CSV quotes them; a header
  # split on every comma had put a resumed run's rows out of line with it
  run = rundir.RunDir.create(tmp_path / "run", {})
  first = {"loss": 1.0, "eval/return[k=0,seed=0]": 2.0, "eval/return[k=0,seed=1]": 3.0,
           "time/wall_s": 4.0}
  logger = rundir.MetricsLogger(run)
  logger.log(10, first)
  logger.close()
  logger = rundir.MetricsLogger(rundir.RunDir(run.path))  # a new session, as on resume
  logger.log(20, {k: v + 10 for k, v in first.items()})
  logger.close()
  assert rundir.read_metrics(run.path) == {
      "env_steps": [10.0, 20.0], "loss": [1.0, 11.0], "eval/return[k=0,seed=0]": [2.0, 12.0],
      "eval/return[k=0,seed=1]": [3.0, 13.0], "time/wall_s": [4.0, 14.0]}


def test_a_row_out_of_line_with_its_header_is_named_not_read(tmp_path):
  (tmp_path / "metrics.csv").write_text('env_steps,"eval/return[k=0,seed=0]"\n10,1\n20,,2\n')
  with pytest.raises(rundir.RunError, match=r"metrics.csv:3: more cells than the header"):
    rundir.read_metrics(tmp_path)
