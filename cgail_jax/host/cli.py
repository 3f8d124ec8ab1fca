"""What the command-line scripts share: their flags parsed (with JAX's compilation cache set
as they say), user errors as one line and exit code 2."""

from __future__ import annotations

import datetime
import os
import sys
import time
from typing import Callable

from cgail_jax import checkpoint, envs
from cgail_jax.host import compile_cache, interrupts, rundir
# The scripts' name for it; it lives below the host, where the data layer records it too.
from cgail_jax.provenance import git_commit  # noqa: F401

USER_ERRORS = (envs.UnknownTaskError, rundir.RunError, checkpoint.CheckpointError,
               FileExistsError, FileNotFoundError, ValueError)
EXIT_USAGE = 2
EXIT_DIVERGED = 3


def parse(cls: type, description: str | None = None, args: list[str] | None = None):
  """``tyro.cli(cls)`` of a script's flags (``args``: default the command line), then JAX's
  persistent compilation cache on or off as its ``compile_cache`` flag says
  (``compile_cache.configure``), before anything compiles."""
  import tyro
  parsed = tyro.cli(cls, description=description, args=args)
  compile_cache.configure(getattr(parsed, "compile_cache", True))
  return parsed


def guarded(main: Callable[[], object]) -> int:
  """Runs ``main``; a user error prints ``error: ...`` on stderr and returns 2.

  Also a user's: an OS error on a path (unwritable, a file where a folder should be, a
  full disk), named by its path. SIGINT and SIGTERM stop the run between chunks
  (``interrupts``): one line with the ``--resume`` command, and 130 or 143.
  """
  try:
    with interrupts.handled():  # its state names the run until the block ends
      try:
        main()
      except interrupts.Interrupted as e:
        print(interrupts.message(e), file=sys.stderr)
        return interrupts.exit_code(e)
  except rundir.TrainingDiverged as e:
    print(f"error: training diverged at {e}; the last good checkpoint is kept",
          file=sys.stderr)
    return EXIT_DIVERGED
  except OSError as e:  # FileExistsError and FileNotFoundError among them
    print(f"error: {os_error_message(e)}", file=sys.stderr)
    return EXIT_USAGE
  except USER_ERRORS as e:
    message = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    print(f"error: {message}", file=sys.stderr)
    return EXIT_USAGE
  return 0


def _process_start() -> float | None:
  """When this process started, on ``time.time()``'s clock (Linux's /proc; else None)."""
  try:
    with open("/proc/self/stat") as f:
      started = int(f.read().rsplit(")", 1)[1].split()[19])  # field 22: clock ticks after boot
    age = time.clock_gettime(time.CLOCK_BOOTTIME) - started / os.sysconf("SC_CLK_TCK")
    return time.time() - age
  except (OSError, ValueError, IndexError, AttributeError):
    return None


_unclaimed_start = [_process_start()]  # the process's start, until a run claims it


def setup_start(began: float) -> float:
  """When a run's set-up began, which metrics.csv's ``time/setup_s`` counts from: the
  process's start for the first run of the process to reach its loop (the interpreter and
  imports included), ``began`` (the run's own start) for any later one (reproduce.py's
  next program) or where the process's start is unknown."""
  start = _unclaimed_start.pop() if _unclaimed_start else None
  return began if start is None else start


def os_error_message(e: OSError) -> str:
  """``path: what went wrong`` for an OSError that names a path, else its first line."""
  if e.filename is None or e.strerror is None:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__
  path = f"{e.filename} -> {e.filename2}" if e.filename2 else str(e.filename)
  return f"{path}: {e.strerror.lower()}"


def timestamp(seconds: float | None = None) -> str:
  """``seconds`` (since the epoch; default now) as local time, e.g. 20261217-120303."""
  moment = (datetime.datetime.now() if seconds is None
            else datetime.datetime.fromtimestamp(seconds))
  return moment.strftime("%Y%m%d-%H%M%S")


def device_description() -> str:
  """E.g. "1x NVIDIA H100 80GB HBM3 (gpu)"; a default matmul precision set by the user
  (JAX_DEFAULT_MATMUL_PRECISION, which changes results on GPUs that use TF32) is appended,
  so every record of a run says it: "1x ... (gpu), matmul precision highest"."""
  import jax
  d = jax.devices()[0]
  text = f"{len(jax.devices())}x {getattr(d, 'device_kind', d.platform)} ({d.platform})"
  if jax.process_count() > 1:
    text += f" over {jax.process_count()} processes"
  precision = getattr(jax.config, "jax_default_matmul_precision", None)
  return text + (f", matmul precision {precision}" if precision is not None else "")
