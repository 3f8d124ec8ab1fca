"""The host loop every trainer shares: run a compiled chunk, then log, evaluate, save."""

from __future__ import annotations

import contextlib
import math
import sys
import threading
import time
from typing import Any, Callable, Sequence

import jax
import numpy as np
from tqdm.auto import tqdm

from cgail_jax.envs import nonfinite
from cgail_jax.host import curves, interrupts, rundir, sharding

# chunk_fn(state, key) -> (state, key, metrics): jitted, one lax.scan of training steps.
ChunkFn = Callable[[Any, Any], tuple[Any, Any, dict]]
# metrics.csv's time split, after time/wall_s (train_loop's docstring says what each holds).
SETUP, COMPILE, TRAIN, EVAL = "time/setup_s", "time/compile_s", "time/train_s", "time/eval_s"


def evaluation_chunks(num_chunks: int, points: int | None) -> frozenset[int]:
  """The chunk indices ``points`` evaluations fall after, spread evenly, the last always
  among them: 10 chunks, 3 points -> {3, 6, 9}; None (or points >= chunks): every chunk."""
  points = num_chunks if points is None else min(points, num_chunks)
  return frozenset(math.ceil(num_chunks * (i + 1) / points) - 1 for i in range(points))


def train_loop(run: rundir.RunDir, chunk_fn: ChunkFn, state, key, *, start_chunk: int,
               num_chunks: int, env_steps_per_chunk: int,
               evaluate: Callable[[Any, int], dict] | None = None,
               summarize: Callable[[dict], dict] = rundir.host_scalars,
               max_seconds: float | None = None, desc: str = "train",
               postfix_key: str | None = None, resume_command: Sequence[str] = (),
               started: float | None = None, task: str | None = None,
               reserve: Callable[[], float] | None = None, setup_from: float | None = None):
  """Runs chunks ``start_chunk .. num_chunks - 1`` and returns (state, key, chunks_done).

  After each chunk: non-finite metrics stop the run (``TrainingDiverged``, naming the
  chunk, env step and quantity) before anything is saved, so the last checkpoint is the
  last good state; otherwise the metrics (and ``evaluate(state, chunk)``'s) go to the CSV
  and TensorBoard and the state is checkpointed; ``curves.png`` is redrawn at most every
  ``curves.EVERY_S`` seconds and when the loop ends. ``max_seconds`` stops after the chunk
  that passes it, or sooner: after a chunk when the next one, timed as the fastest so far
  (from one chunk's dispatch to the next's), would end past it. At least one chunk runs; the
  checkpoint lets ``--resume`` continue. ``reserve()``: the seconds the caller's work after
  the loop will take (a final evaluation), kept free of chunks, so that the process ends
  within ``max_seconds`` and one chunk.

  The next chunk is dispatched once a chunk is evaluated, before it is logged and saved (the
  device trains while the host writes), so whether it runs (a signal, the budget) is decided
  then; a chunk that fails its finite check was never followed by one.

  A chunk whose env steps were not all finite (``nonfinite.METRIC``, summed over it) prints
  one warning line naming ``task``, and the run's count goes on the progress bar.

  ``time/wall_s`` counts on from the run's previous sessions (the last value of its
  metrics.csv, ``rundir.cumulative_wall``) when ``start_chunk`` > 0, so the column is the
  run's whole training time; ``max_seconds`` is this session's budget, counted from
  ``started`` (a ``time.time()``; default: this call), so a caller can count its own set-up.

  The time split, seconds, beside it: ``time/setup_s`` on the session's first row, from
  ``setup_from`` (a ``time.time()``; default: this call) to that chunk's dispatch;
  ``time/train_s``, the chunk from its dispatch until its metrics reach the host (its
  compilation on the first row); ``time/eval_s``, ``evaluate``'s call (about 0 after a chunk
  it leaves out); ``time/compile_s``, JAX's compiling (tracing, lowering, XLA) in that chunk
  and its evaluation: the session's compile on its first row, above 0 after that only where
  a program compiles again.

  SIGINT or SIGTERM (``interrupts``) stops it after the chunk that runs is saved; the
  caller writes what it writes at the end, then ``interrupts.raise_if_requested``. An
  interruption's message names ``resume_command``. After this session's first chunk one
  line estimates the rest from that chunk's time less its compilation.

  On several hosts every process runs this loop: the metrics reach each of them whole
  (``sharding.to_host``) and process 0's clock decides when to stop, so all stop together.
  """
  if start_chunk > 0:
    rundir.drop_rows_after(run.path, start_chunk * env_steps_per_chunk)
  logger = rundir.MetricsLogger(run)
  history = rundir.read_metrics(run.path) if start_chunk > 0 else {}
  wall_offset = (rundir.cumulative_wall(history.get("time/wall_s", [])) or [0.0])[-1]
  nonfinite_total = sum(history.get(nonfinite.METRIC, []))  # the run's, all sessions
  shown = {}  # the progress bar's postfix
  interrupts.watch(run.path, resume_command, start_chunk)
  start = time.time()
  budget_from = start if started is None else started
  done = start_chunk
  bar = tqdm(total=num_chunks, initial=start_chunk, desc=desc, unit="chunk",
             dynamic_ncols=True, disable=not sharding.is_main())
  fastest = float("inf")
  drawn_at, drawn = start, start_chunk  # curves.png: when, and after which chunk, last drawn
  # its first drawing, after chunk 1, would import matplotlib: done beside chunk 1 instead
  threading.Thread(target=curves.preload, daemon=True).start()
  try:
    with interrupts.stopping_between_chunks(), CompileClock() as compiling:
      # chunk N + 1 is dispatched as soon as chunk N is evaluated, so the device trains it
      # while the host logs, draws and saves chunk N (a median 0.34 s of a 6 s Ant chunk,
      # 2.46 s of the 20-run program's 17 s, on an H200: docs/usage.md)
      chunk_start, compiled_before = time.time(), 0.0  # the first dispatch compiles it
      in_flight = chunk_fn(state, key) if start_chunk < num_chunks else None
      for chunk in range(start_chunk, num_chunks):
        new_state, new_key, metrics = in_flight
        env_steps = (chunk + 1) * env_steps_per_chunk
        metrics = sharding.to_host(metrics)
        trained = time.time()
        rundir.check_finite(metrics, f"chunk {chunk + 1} (env step {env_steps})")
        state, key = new_state, new_key
        row = summarize(metrics)
        evaluating = time.time()
        if evaluate is not None:
          row.update(evaluate(state, chunk))
        evaluated = time.time()
        row["time/wall_s"] = wall_offset + time.time() - start
        if chunk == start_chunk:
          row[SETUP] = round(chunk_start - (start if setup_from is None else setup_from), 3)
        row.update({COMPILE: round(compiling.seconds - compiled_before, 3),
                    TRAIN: round(trained - chunk_start, 3),
                    EVAL: round(evaluated - evaluating, 3)})
        done = chunk + 1
        # whether chunk done + 1 runs, decided before it is dispatched: a signal, or the
        # budget, which the fastest chunk so far (dispatch to dispatch) would pass
        took = time.time() - chunk_start
        fastest = min(fastest, took)
        stop = None
        signum = int(sharding.broadcast(np.int32(interrupts.requested() or 0)))
        if signum:  # process 0's signal stops every process after the same chunk
          interrupts.request(signum)
          stop = "signal"
        elif done < num_chunks and max_seconds is not None:
          elapsed = time.time() - budget_from
          after = 0.0 if reserve is None else reserve()
          if sharding.broadcast(np.int32(elapsed + fastest + after > max_seconds)):
            stop = ("reached" if elapsed > max_seconds else
                    "would be passed by the next chunk" + (
                        f" and the {_duration(after)} after the loop" if after else ""))
        if done < num_chunks and stop is None:
          chunk_start, compiled_before = time.time(), compiling.seconds
          in_flight = chunk_fn(state, key)
        logger.log(env_steps, row)
        if time.time() - drawn_at >= curves.EVERY_S:
          curves.update(run.path)  # curves.png, redrawn from metrics.csv
          drawn_at, drawn = time.time(), done
        run.save_checkpoint(done, {"state": state, "key": key})
        interrupts.saved(done)
        bar.update(1)
        if postfix_key and isinstance(row.get(postfix_key), float):  # blank: not evaluated
          shown[postfix_key.split("/")[-1]] = f"{row[postfix_key]:.4g}"
        if row.get(nonfinite.METRIC):
          nonfinite_total += row[nonfinite.METRIC]
          shown["nonfinite"] = f"{nonfinite_total:.0f}"
          if sharding.is_main():
            bar.write(nonfinite_warning(task or desc, row[nonfinite.METRIC], chunk + 1,
                                        env_steps, nonfinite_total), file=sys.stderr)
        if shown:
          bar.set_postfix(shown)
        if chunk == start_chunk and done < num_chunks and sharding.is_main():
          bar.write(estimate(took, row[COMPILE], num_chunks - done))
        if stop == "signal":
          break
        if stop is not None:
          if sharding.is_main():
            bar.write(f"stopping after chunk {done}: --max-seconds {max_seconds:g} {stop}")
          break
  finally:
    bar.close()
    logger.close()
    if done > drawn:  # the chunks since the last drawing, however the loop ended
      curves.update(run.path)
  return state, key, done


def nonfinite_warning(task: str, count: float, chunk: int, env_steps: int,
                      total: float) -> str:
  """The line after a chunk in which ``count`` env steps were not finite."""
  return (f"warning: {task}: {count:.0f} env steps of chunk {chunk} (to env step {env_steps}) "
          f"were not finite (NaN or inf); each ended its episode and reset its env, and is "
          f"left out of training ({total:.0f} in this run)")


def estimate(chunk_s: float, compile_s: float, chunks_left: int) -> str:
  """The line the loop prints after a session's first chunk: the rest, at that chunk's
  time less its compilation."""
  per_chunk = max(chunk_s - compile_s, 0.0)
  return (f"first chunk: {_duration(chunk_s)}, {_duration(min(compile_s, chunk_s))} of it "
          f"compiling; the {chunks_left} left should take about "
          f"{_duration(per_chunk * chunks_left)} at {_duration(per_chunk)} each")


def _duration(seconds: float) -> str:
  if seconds < 120:
    return f"{seconds:.2g} s" if seconds < 10 else f"{seconds:.0f} s"
  if seconds < 90 * 60:
    return f"{seconds / 60:.0f} min"
  return f"{seconds / 3600:.1f} h"


class Longest:
  """The longest time of the calls it makes, their compilation left out: of an evaluation,
  what the same evaluation after the loop will take (``train_loop``'s ``reserve``)."""

  def __init__(self):
    self.seconds = 0.0

  def __call__(self, fn: Callable[[], Any]):
    start = time.time()
    with CompileClock() as compiling:
      out = fn()
    self.seconds = max(self.seconds, time.time() - start - compiling.seconds)
    return out


# JAX's compilation steps (tracing, lowering, XLA), each reported once per program compiled.
COMPILE_EVENTS = ("/jax/core/compile/jaxpr_trace_duration",
                  "/jax/core/compile/jaxpr_to_mlir_module_duration",
                  "/jax/core/compile/backend_compile_duration")


class CompileClock(contextlib.AbstractContextManager):
  """Seconds JAX spent compiling while the block ran (``jax.monitoring`` events), in the
  thread that entered it: one compiling beside it (``ahead.py``) costs this one nothing."""

  def __init__(self):
    self.seconds = 0.0
    self._thread = threading.get_ident()

  def _listen(self, event: str, duration: float, **kwargs) -> None:
    if event in COMPILE_EVENTS and threading.get_ident() == self._thread:
      self.seconds += duration

  def __enter__(self):
    jax.monitoring.register_event_duration_secs_listener(self._listen)
    return self

  def __exit__(self, *exc):
    jax.monitoring.unregister_event_duration_listener(self._listen)
    return False
