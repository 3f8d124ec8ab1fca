"""JAX's persistent compilation cache, on for every command that compiles: a second run of
the same command loads its XLA programs from disk instead of compiling them again.

Where: ``$CGAIL_JAX_CACHE_DIR`` if set, else jax's own ``JAX_COMPILATION_CACHE_DIR`` if
set, else ``$XDG_CACHE_HOME/cgail_jax/jax``, else ``~/.cache/cgail_jax/jax``. Every
script's ``--no-compile-cache`` turns it off. jax's own ``JAX_*`` variables for the
thresholds win over ours. Only the compile is saved: tracing and lowering still run.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Annotated

import tyro

ENV_DIR = "CGAIL_JAX_CACHE_DIR"
# Every program, not jax's default of those compiled in a second or more: the set-up's small
# ones (the env's model copies, the demos' statistics, keys) are dozens of compiles, each
# slower on a GPU than a read. Hopper's smoke run on the CPU: 73 files, 2.6 MB.
MIN_COMPILE_SECONDS = 0.0
MIN_ENTRY_BYTES = -1  # jax: no size floor, and none of its own chosen later

HELP = ("JAX's persistent compilation cache: compiled programs are kept in "
        f"${ENV_DIR}, else $XDG_CACHE_HOME/cgail_jax/jax or ~/.cache/cgail_jax/jax, so "
        "running the same command again loads them instead of compiling; "
        "--no-compile-cache turns it off (docs/usage.md).")
# The flag of every script that compiles; ``cli.parse`` reads it.
Flag = Annotated[bool, tyro.conf.arg(help=HELP)]


def directory() -> Path:
  """Where the cache lives (the module docstring's order)."""
  if os.environ.get(ENV_DIR):
    return Path(os.environ[ENV_DIR]).expanduser()
  if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
    return Path(os.environ["JAX_COMPILATION_CACHE_DIR"]).expanduser()
  base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
  return Path(base).expanduser() / "cgail_jax" / "jax"


def configure(enabled: bool = True) -> Path | None:
  """Turns the cache on in ``directory()`` (returned) or, ``enabled`` False, off (None).
  Call it before the first compile; a later call (a second command in one process) takes
  effect for the programs compiled after it. A folder that cannot be made turns the cache
  off with one warning line: a run does not need it."""
  import jax
  from jax.experimental.compilation_cache import compilation_cache as cc
  cc.reset_cache()  # jax opens the cache once, at its first compile: open it again
  if not enabled:
    jax.config.update("jax_enable_compilation_cache", False)
    return None
  path = directory()
  try:
    path.mkdir(parents=True, exist_ok=True)
  except OSError as e:
    print(f"warning: compile cache off: {path}: {(e.strerror or str(e)).lower()}",
          file=sys.stderr)
    jax.config.update("jax_enable_compilation_cache", False)
    return None
  if "JAX_ENABLE_COMPILATION_CACHE" not in os.environ:
    jax.config.update("jax_enable_compilation_cache", True)
  jax.config.update("jax_compilation_cache_dir", str(path))
  for name, value in (("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS),
                      ("jax_persistent_cache_min_entry_size_bytes", MIN_ENTRY_BYTES)):
    if name.upper() not in os.environ:
      jax.config.update(name, value)
  return path
