"""Run directories: config, metrics (CSV and TensorBoard), orbax checkpoints, results.

Layout of a run directory::

    config.json          what was asked for (the exact, typed config)
    metrics.csv          one row per chunk (its time/ columns: loop.train_loop's docstring)
    tb/                  TensorBoard scalars, grouped by the metric's prefix
    checkpoints/chunk_N  the full training state after chunk N (the last two kept)
    eval.json            the final evaluation

Shared by every trainer (experts, GAIL/C-GAIL/AIRL, BC, DAgger), so they differ only in
what a chunk computes. On several hosts (``sharding.py``) every process runs the same calls
and process 0 alone writes.
"""

from __future__ import annotations

import csv
import math
import os
import shutil
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import jax
import numpy as np

from cgail_jax import checkpoint
from cgail_jax.envs import nonfinite
from cgail_jax.host import sharding

CONFIG = "config.json"
KEEP_CHECKPOINTS = 2


class RunError(ValueError):
  """A run directory that cannot be created or resumed as asked."""


class TrainingDiverged(RuntimeError):
  """A non-finite metric; the last good checkpoint is kept."""


class RunDir:
  """One run's directory on disk."""

  def __init__(self, path: Path):
    self.path = Path(path)

  @classmethod
  def create(cls, path, config: dict, force: bool = False) -> "RunDir":
    path = Path(path)
    check_creatable(path)
    # On several hosts process 0's view decides for all (a folder only one host saw would
    # stop one process and leave the others waiting for it).
    exists = bool(sharding.broadcast(np.int32(path.exists() and any(path.iterdir()))))
    if exists and not force:
      raise RunError(f"{path}: run directory already exists (pass --force to replace it)")
    if sharding.is_main():
      if exists:
        shutil.rmtree(path)
      try:
        path.mkdir(parents=True, exist_ok=True)
        checkpoint.write_json(path / CONFIG, config)
      except OSError as e:
        raise RunError(f"{path}: cannot write the run directory there "
                       f"({(e.strerror or str(e)).lower()})") from e
    sharding.sync("cgail_jax: run directory created")
    return cls(path)

  @classmethod
  def open(cls, path) -> "RunDir":
    """An existing run to resume; a clear error if ``path`` is not one."""
    path = Path(path)
    if not path.is_dir():
      raise RunError(f"{path}: no such run directory")
    if not (path / CONFIG).is_file():
      raise RunError(f"{path}: not a run directory (no {CONFIG})")
    run = cls(path)
    if run.latest_checkpoint() is None:
      raise RunError(f"{path}: run has no checkpoint to resume from")
    return run

  @property
  def config(self) -> dict:
    return checkpoint.read_json(self.path / CONFIG)

  def checkpoints(self) -> list[tuple[int, Path]]:
    root = self.path / "checkpoints"
    if not root.is_dir():
      return []
    found = []
    for p in root.iterdir():
      if p.name.startswith("chunk_") and (p / "done").is_file():
        found.append((int(p.name.split("_")[1]), p))
    return sorted(found)

  def latest_checkpoint(self) -> tuple[int, Path] | None:
    found = self.checkpoints()
    return found[-1] if found else None

  def save_checkpoint(self, chunk: int, tree: Any) -> None:
    """Writes chunk ``chunk``'s checkpoint; only its ``done`` file, written last, makes it
    one (a process killed while writing leaves a folder that ``checkpoints`` skips). An OS
    error (a full disk) removes the partial folder and names the last complete one."""
    target = self.path / "checkpoints" / f"chunk_{chunk:06d}"
    try:
      checkpoint.save_pytree(target / "state", tree)  # every process: it gathers the state
      if sharding.is_main():
        (target / "done").write_text(str(time.time()))  # marks the checkpoint complete
    except OSError as e:
      shutil.rmtree(target, ignore_errors=True)
      latest = self.latest_checkpoint()
      kept = f"chunk {latest[0]}'s is kept" if latest else "no earlier one exists"
      raise RunError(f"{target}: checkpoint not written ({(e.strerror or str(e)).lower()}); "
                     f"{kept}") from e
    if sharding.is_main():
      for _, old in self.checkpoints()[:-KEEP_CHECKPOINTS]:
        shutil.rmtree(old)
    sharding.sync(f"cgail_jax: checkpoint {chunk} saved")

  def restore_checkpoint(self, template: Any) -> tuple[int, Any]:
    latest = self.latest_checkpoint()
    if latest is None:
      raise RunError(f"{self.path}: run has no checkpoint to resume from")
    chunk, path = latest
    return chunk, checkpoint.restore_pytree(path / "state", template)

  def write_json(self, name: str, obj: Any) -> None:
    if sharding.is_main():
      checkpoint.write_json(self.path / name, obj)


def check_creatable(path, flag: str | None = None) -> None:
  """A ``RunError`` if a folder cannot be made at ``path``: an existing file there or above
  it, or a nearest existing folder this user may not write (as root only the mkdir
  itself can tell, e.g. under /sys)."""
  path = Path(path)
  named = f"{flag} {path}" if flag else str(path)
  if path.exists() and not path.is_dir():
    raise RunError(f"{named}: is a file, not a folder")
  parent = path
  while not parent.exists():
    if parent == parent.parent:
      return
    parent = parent.parent
  if not parent.is_dir():
    raise RunError(f"{named}: {parent} is a file, not a folder")
  if not os.access(parent, os.W_OK | os.X_OK):
    raise RunError(f"{named}: {parent} is not writable")


class MetricsLogger:
  """Appends scalar rows to ``metrics.csv`` and to TensorBoard (if tensorboardX loads);
  on several hosts, process 0's logger writes and the others' do nothing."""

  def __init__(self, run: RunDir):
    self._csv_path = run.path / "metrics.csv"
    self._fields: list[str] | None = None
    self._tb = None
    self._active = sharding.is_main()
    if not self._active:
      return
    if self._csv_path.is_file():  # a resumed run: append under its header
      with open(self._csv_path, newline="") as f:
        header = next(csv.reader(f), [])  # quoted names: "eval/return[k=0,seed=0]"
      self._fields = header or None
    try:
      from tensorboardX import SummaryWriter
      self._tb = SummaryWriter(str(run.path / "tb"))
    except ImportError:  # TensorBoard is a convenience, the CSV is the record
      self._tb = None

  def log(self, step: int, row: dict[str, float]) -> None:
    if not self._active:
      return
    row = {"env_steps": step, **row}
    if self._fields is None:
      self._fields = list(row)
      with open(self._csv_path, "w", newline="") as f:
        csv.writer(f).writerow(self._fields)
    with open(self._csv_path, "a", newline="") as f:
      csv.writer(f).writerow([_fmt(row.get(k, "")) for k in self._fields])
    if self._tb is not None:
      for k, v in row.items():
        if k != "env_steps" and isinstance(v, (int, float)) and math.isfinite(v):
          self._tb.add_scalar(k if "/" in k else f"charts/{k}", v, step)
      self._tb.flush()

  def close(self) -> None:
    if self._tb is not None:
      self._tb.close()


def _fmt(v):
  return f"{v:.6g}" if isinstance(v, float) else v


def check_finite(metrics: dict[str, Any], where: str) -> None:
  """Raises ``TrainingDiverged`` naming the first non-finite quantity in ``metrics``."""
  for name, value in sorted(metrics.items()):
    arr = np.asarray(value)
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
      raise TrainingDiverged(f"{where}: {name} is not finite (NaN or inf)")


# Per-step means over a count: over a chunk each is weighted by its count, so steps in which
# no episode ended (value 0, count 0) do not pull the chunk's mean return down.
COUNT_WEIGHTED = {"env/episode_return": "env/episodes", "env/episode_length": "env/episodes"}
# Counts, summed over a chunk's steps (and its runs) rather than averaged.
SUMMED = (nonfinite.METRIC,)


def host_scalars(metrics: dict[str, Any], reduce: Callable = np.mean) -> dict[str, float]:
  """Device metrics (any shape) to host floats, reduced over chunk steps (and runs).

  A metric of ``COUNT_WEIGHTED`` present with its count is their weighted mean instead,
  NaN when the count is 0 throughout (no episode ended in the chunk); one of ``SUMMED``,
  its sum.
  """
  host = {k: np.asarray(v) for k, v in jax.device_get(metrics).items()}
  out = {k: float(np.sum(v) if k in SUMMED else reduce(v)) for k, v in host.items()}
  for name, count in COUNT_WEIGHTED.items():
    if name in host and count in host:
      total = float(np.sum(host[count]))
      out[name] = (float(np.sum(host[name] * host[count])) / total if total > 0
                   else float("nan"))
  return out


def host_scalars_per_run(metrics: dict[str, Any], labels: Sequence[str],
                         names: Sequence[str]) -> dict[str, float]:
  """``host_scalars`` (each metric's mean over steps and runs), and for each metric in
  ``names`` that is present one ``name[label]`` column per run: ``host_scalars`` of that
  run's steps (a ``COUNT_WEIGHTED`` one weighted by its count). Metrics' leading axis is the
  runs, in ``labels``' order; with one run there is nothing to add."""
  host = jax.device_get(metrics)  # one transfer; host_scalars' own is then a no-op
  out = host_scalars(host)
  if len(labels) > 1:
    wanted = [n for n in names if n in host]
    counts = [COUNT_WEIGHTED[n] for n in wanted if COUNT_WEIGHTED.get(n) in host]
    for i, label in enumerate(labels):
      run = host_scalars({n: np.asarray(host[n])[i] for n in {*wanted, *counts}})
      out.update({f"{name}[{label}]": run[name] for name in wanted})
  return out


def accelerator_note() -> str | None:
  """A warning line when JAX sees no accelerator, else None."""
  platforms = {d.platform for d in jax.devices()}
  if not platforms <= {"cpu"}:
    return None
  note = ("no GPU/TPU visible to JAX: running on the CPU, which is 100-1000x slower "
          "than one GPU for MJX tasks")
  if len(os.sched_getaffinity(0)) > 1:
    # jaxlib 0.10.2 on 2 cores: each batched Cholesky kernel (MJX factors its mass matrix
    # every step) waits on the intra-op pool it runs in; as many at once as the pool has
    # threads and the process hangs at 0% CPU (README, "Known problems").
    note += ("; if it stalls at 0% CPU, rerun under `taskset -c 0` (a jaxlib CPU "
             "deadlock, README 'Known problems')")
  return note


def read_metrics(path) -> dict[str, list[float]]:
  """``metrics.csv`` of a run as columns of floats (blank cells skipped)."""
  csv_path = Path(path) / "metrics.csv"
  if not csv_path.is_file():
    return {}
  columns: dict[str, list[float]] = {}
  with open(csv_path, newline="") as f:
    for n, row in enumerate(csv.DictReader(f), start=2):
      if None in row:  # DictReader's key for the cells past the header's
        raise RunError(f"{csv_path}:{n}: more cells than the header has (a row a resumed "
                       "run wrote before commit 5cf0b1f, out of line with it)")
      for k, v in row.items():
        if v not in ("", None):
          columns.setdefault(k, []).append(float(v))
  return columns


def drop_rows_after(path, env_steps: int) -> None:
  """Drops the rows of ``metrics.csv`` past ``env_steps``: a chunk logged but killed while
  its checkpoint was written, which a resume trains again (one row per chunk stays)."""
  csv_path = Path(path) / "metrics.csv"
  if not sharding.is_main() or not csv_path.is_file():
    return
  with open(csv_path, newline="") as f:
    rows = list(csv.reader(f))
  kept = rows[:1] + [r for r in rows[1:] if r and float(r[0]) <= env_steps]
  if len(kept) == len(rows):
    return
  tmp = csv_path.with_suffix(".csv.tmp")
  with open(tmp, "w", newline="") as f:
    csv.writer(f).writerows(kept)
  os.replace(tmp, csv_path)


def fill_last_row(path, cells: dict[str, float]) -> None:
  """Writes ``cells`` into the last row of ``metrics.csv`` (an evaluation taken after that
  row was logged, where --eval-points had left it blank); columns not in the header stay
  out."""
  csv_path = Path(path) / "metrics.csv"
  if not sharding.is_main() or not csv_path.is_file():
    return
  with open(csv_path, newline="") as f:
    rows = list(csv.reader(f))
  where = {name: i for i, name in enumerate(rows[0])}
  for name, value in cells.items():
    if name in where:
      rows[-1][where[name]] = _fmt(value)
  tmp = csv_path.with_suffix(".csv.tmp")
  with open(tmp, "w", newline="") as f:
    csv.writer(f).writerows(rows)
  os.replace(tmp, csv_path)


def cumulative_wall(values: Sequence[float]) -> list[float]:
  """A ``time/wall_s`` column made monotone across sessions: each value below the one before
  starts a session whose clock restarted at 0 (runs resumed before ``loop.train_loop``
  counted on), so the previous session's last value is added to it and to what follows.
  [1, 2, 3, 0.5, 1.5] -> [1, 2, 3, 3.5, 4.5]. A restarted session whose first value is not
  below the last one (its first chunk outlasting the whole session before) cannot be seen.
  """
  out, offset, prev = [], 0.0, None
  for v in values:
    if prev is not None and v < prev:
      offset += prev
    out.append(round(offset + v, 6))  # no float noise in the CSVs (4298.610000000001)
    prev = v
  return out


def plateaued(values: list[float], tolerance: float) -> bool:
  """Whether the last two values are within ``tolerance`` (relative) of each other."""
  if len(values) < 2:
    return False
  a, b = values[-2], values[-1]
  return abs(b - a) <= tolerance * max(abs(a), abs(b), 1e-8)
