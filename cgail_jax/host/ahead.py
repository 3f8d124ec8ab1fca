"""A sweep's initial state made, and its evaluation compiled, on a thread while chunk 1
compiles.

The chunk program needs only the state's shapes, dtypes and layout, which tracing the init
program gives (``jax.eval_shape``) without compiling it; so the init program's compile and
run (an MJX task's reset among them), then the evaluation's compile, go on beside chunk 1's
compile, which releases the GIL, instead of before and after it. The runner's first
``chunk_fn`` compiles the chunk for ``Pending.abstract``, then takes ``Pending.result()``.
"""

from __future__ import annotations

import contextlib
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable

import jax


class Pending:
  """``make()``'s result, computed on a thread from the moment this is made; ``abstract``:
  its ``jax.ShapeDtypeStruct``s, layouts included, known before it."""

  def __init__(self, make: Callable[[], Any], abstract: Any):
    self.abstract = abstract
    # jax's config contexts are per thread: the thread traces under this one's precision
    self._precision = jax.config.jax_default_matmul_precision
    self._pool = ThreadPoolExecutor(1, thread_name_prefix="cgail-ahead")
    self._future = self._submit(make)

  def _submit(self, job: Callable[[], Any]):
    def work():
      with (contextlib.nullcontext() if self._precision is None
            else jax.default_matmul_precision(self._precision)):
        return job()
    return self._pool.submit(work)

  def result(self):
    """The state (waits for it); the thread's error, if it raised one."""
    return self._future.result()

  def then_compile(self, jitted, *args):
    """``jitted`` compiled for ``args`` (arrays or their shapes) on the thread, after the
    state; returned as a function whose first call waits for that compile, so that the
    program is not compiled twice."""
    compiled = self._submit(lambda: jitted.lower(*args).compile())

    def call(*a):
      compiled.result()
      return jitted(*a)

    return call


def worthwhile() -> bool:
  """Whether to make a state ahead: in one process (on several, each keeps one order of its
  collectives) with more than two cores to run on. On one the two compiles only take turns
  (Hopper's smoke run under ``taskset -c 0``: 114 s so, 105 s without); on two, this
  project's CPU machine, runs showed no gain either way and the tests' two workers fill
  both."""
  cores = (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
           else os.cpu_count() or 1)
  return jax.process_count() == 1 and cores > 2


def layout(state):
  """The sharding of each leaf of ``state``, or of a ``Pending`` one's ``abstract``."""
  return jax.tree.map(lambda x: x.sharding,
                      state.abstract if isinstance(state, Pending) else state)


def resolved(state):
  """``state``, or a ``Pending`` state's result."""
  return state.result() if isinstance(state, Pending) else state


def abstract(shapes, shardings):
  """``jax.ShapeDtypeStruct``s of ``shapes`` (``jax.eval_shape``'s) laid out as
  ``shardings`` (a tree of the same structure)."""
  return jax.tree.map(lambda s, sh: jax.ShapeDtypeStruct(s.shape, s.dtype, sharding=sh,
                                                         weak_type=s.weak_type),
                      shapes, shardings)
