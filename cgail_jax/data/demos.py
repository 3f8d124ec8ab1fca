"""Expert demonstrations on disk: save, load and validate them (their in-memory types and
on-device sampling: ``trajectories``, re-exported here).

On disk a task's demos are two files in ``<data_dir>/demos/``:

* ``<task>.npz``: the trajectory layout of HumanCompatibleAI ``imitation``'s npz files
  (its old ``types.save``): ``obs`` float32 [sum(T_i + 1), obs_size] (each trajectory
  contributes its T_i + 1 observations, the final one included), ``acts`` float32
  [sum(T_i), act_size], ``rews`` float32 [sum(T_i)] (absent when the rewards are unknown),
  ``terminal`` bool [n_traj] (the episode ended by termination, not by the time limit) and
  ``indices`` int64 [n_traj - 1] = ``cumsum(T)[:-1]``, the split points of ``acts``. No
  ``infos``: without object arrays the file loads with ``allow_pickle=False``.
* ``<task>.json``: the sidecar: task and sizes, solver settings, expert and random return
  statistics, trajectory lengths, the git commit and date that made it, ``format_version``
  and ``sha256`` (see ``checksum``).

The data directory is ``<repo>/data`` unless ``$CGAIL_DATA_DIR`` or a ``data_dir``
argument says otherwise. Every problem a user can cause raises ``DemoError`` with one line
naming the file and what is wrong.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import secrets
from pathlib import Path
from typing import Sequence

import numpy as np

from cgail_jax import envs, provenance
from cgail_jax.data.trajectories import (DemoError, ExpertBatch, ExpertData, Trajectories,
                                         checksum, sample)

FORMAT_VERSION = 1
MIN_RANDOM_EPISODES = 50
REPO_ROOT = Path(__file__).resolve().parents[2]
DATA_DIR_ENV = "CGAIL_DATA_DIR"

# Keys of an npz in this format; ``infos`` is tolerated (never unpickled) and not hashed.
_REQUIRED_KEYS = ("obs", "acts", "terminal", "indices")
_HASHED_KEYS = _REQUIRED_KEYS + ("rews",)


class DemoExistsError(DemoError, FileExistsError):
  """``save`` or an ``imitation_io`` export would replace an existing file."""


class UnknownDemoTaskError(DemoError, envs.UnknownTaskError):
  """A task name that ``envs.task_spec`` does not know."""


def data_root(override: str | os.PathLike | None = None) -> Path:
  """The data directory: ``override``, else ``$CGAIL_DATA_DIR``, else ``<repo>/data``."""
  if override is not None:
    return Path(override)
  return Path(os.environ.get(DATA_DIR_ENV) or REPO_ROOT / "data")


def demo_path(task: str, path: str | os.PathLike | None = None,
              data_dir: str | os.PathLike | None = None) -> Path:
  """Where ``task``'s npz lives: ``path`` if given, else
  ``<data_dir>/demos/<envs.file_name(task)>.npz`` (a built-in task's own name)."""
  _spec(task)
  if path is not None:
    return Path(path)
  return data_root(data_dir) / "demos" / f"{envs.file_name(task)}.npz"


def sidecar_path(npz_path: str | os.PathLike) -> Path:
  return Path(npz_path).with_suffix(".json")


def _spec(task: str) -> envs.TaskSpec:
  try:
    return envs.task_spec(task)
  except envs.UnknownTaskError as e:
    raise UnknownDemoTaskError(str(e)) from None


def _check_trajectories(t: Trajectories, where: Path | str, spec: envs.TaskSpec) -> None:
  """Raises DemoError unless ``t`` has the task's sizes, consistent lengths, finite values."""
  n = len(t.lengths)
  checks = [
      (t.obs.ndim == 2 and t.obs.shape[1] == spec.observation_size,
       f"obs has shape {t.obs.shape}, expected [rows, {spec.observation_size}]"),
      (t.acts.ndim == 2 and t.acts.shape[1] == spec.action_size,
       f"acts has shape {t.acts.shape}, expected [rows, {spec.action_size}]"),
      (n >= 1 and np.all(t.lengths >= 1), "every trajectory needs at least one action"),
      (t.terminal.shape == (n,), f"terminal has shape {t.terminal.shape}, expected ({n},)"),
      (len(t.acts) == t.lengths.sum(),
       f"acts has {len(t.acts)} rows but indices/terminal give {t.lengths.sum()}"),
      (len(t.obs) == t.lengths.sum() + n,
       f"obs has {len(t.obs)} rows, expected {t.lengths.sum() + n} (T + 1 per trajectory)"),
      (t.rews is None or t.rews.shape == (len(t.acts),),
       f"rews has shape {None if t.rews is None else t.rews.shape}, expected "
       f"({len(t.acts)},)"),
  ]
  for ok, what in checks:
    if not ok:
      raise DemoError(f"{where}: {what}")
  for key, a in t.arrays().items():
    if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
      raise DemoError(f"{where}: {key} has {np.size(a) - np.isfinite(a).sum()} NaN/inf "
                      "values")


def _lengths_from(indices: np.ndarray, n_traj: int, n_acts: int, where) -> np.ndarray:
  """T_i from imitation's ``indices`` (split points of acts), checked."""
  if indices.ndim != 1 or len(indices) != n_traj - 1:
    raise DemoError(f"{where}: indices has shape {indices.shape}, expected ({n_traj - 1},) "
                    f"for the {n_traj} trajectories of terminal")
  if indices.size and (indices.dtype.kind not in "iuf" or np.any(indices != np.round(indices))):
    raise DemoError(f"{where}: indices must be integers, got dtype {indices.dtype}")
  bounds = np.concatenate([[0], indices.astype(np.int64), [n_acts]])
  lengths = np.diff(bounds)
  if np.any(lengths < 1):
    raise DemoError(f"{where}: indices {indices.tolist()[:8]} are not strictly increasing "
                    f"within (0, {n_acts})")
  return lengths


def _open_npz(path: Path) -> dict[str, np.ndarray]:
  """The arrays of ``path`` except ``infos`` (never unpickled)."""
  if not path.is_file():
    raise DemoError(f"{path}: no such demo file")
  try:
    with np.load(path, allow_pickle=False) as npz:
      return {k: npz[k] for k in npz.files if k != "infos"}
  except Exception as e:  # noqa: BLE001 -- a corrupt zip raises many types (zlib.error,
    # BadZipFile, NotImplementedError for garbled flags, ...); all mean "unreadable"
    first_line = (str(e).splitlines() or [""])[0]
    raise DemoError(f"{path}: not a readable npz ({type(e).__name__}: {first_line})") from None


def _trajectories_from(arrays: dict[str, np.ndarray], where) -> Trajectories:
  missing = [k for k in _REQUIRED_KEYS if k not in arrays]
  if missing:
    raise DemoError(f"{where}: missing arrays {missing}; has {sorted(arrays)}")
  obs, acts, terminal = arrays["obs"], arrays["acts"], arrays["terminal"]
  if terminal.ndim != 1 or len(terminal) == 0:
    raise DemoError(f"{where}: terminal has shape {terminal.shape}, expected [n_traj >= 1]")
  lengths = _lengths_from(arrays["indices"], len(terminal), len(acts), where)
  return Trajectories(obs, acts, arrays.get("rews"), terminal, lengths)


def _read_json(path: Path) -> dict:
  if not path.is_file():
    raise DemoError(f"{path}: no such sidecar file (every demo npz needs its .json)")
  try:
    meta = json.loads(path.read_text())
  except (json.JSONDecodeError, UnicodeDecodeError) as e:
    raise DemoError(f"{path}: sidecar is not valid JSON ({e})") from None
  if not isinstance(meta, dict):
    raise DemoError(f"{path}: sidecar must hold a JSON object")
  return meta


def read_meta(task: str, path: str | os.PathLike | None = None,
              data_dir: str | os.PathLike | None = None) -> dict:
  """The sidecar of ``task``'s demos (the npz is not read), checked against the task."""
  spec = _spec(task)
  side = sidecar_path(demo_path(task, path, data_dir))
  meta = _read_json(side)
  missing = [k for k in ("format_version", "task", "observation_size", "action_size",
                         "sha256", "has_rewards") if k not in meta]
  if missing:
    raise DemoError(f"{side}: sidecar lacks {missing}")
  if meta["format_version"] != FORMAT_VERSION:
    raise DemoError(f"{side}: format_version {meta['format_version']!r}, this code reads "
                    f"{FORMAT_VERSION}")
  if meta["task"] != task:
    raise DemoError(f"{side}: sidecar is for task {meta['task']!r}, not {task!r}")
  sizes = (meta["observation_size"], meta["action_size"])
  if sizes != (spec.observation_size, spec.action_size):
    raise DemoError(f"{side}: sidecar gives obs/action sizes {sizes}, task {task!r} has "
                    f"({spec.observation_size}, {spec.action_size})")
  return meta


def read_trajectories(task: str, path: str | os.PathLike | None = None,
                      data_dir: str | os.PathLike | None = None
                      ) -> tuple[Trajectories, dict]:
  """``task``'s demos as stored (numpy, host) and the sidecar, after every check."""
  npz = demo_path(task, path, data_dir)
  if not npz.is_file():
    raise DemoError(f"{npz}: no such demo file")
  meta = read_meta(task, npz)
  arrays = _open_npz(npz)
  unknown = sorted(set(arrays) - set(_HASHED_KEYS))
  if unknown:
    raise DemoError(f"{npz}: unexpected arrays {unknown}")
  if checksum(arrays) != meta["sha256"]:
    raise DemoError(f"{npz}: checksum mismatch with {sidecar_path(npz).name} (file changed "
                    "or corrupt)")
  if ("rews" in arrays) != bool(meta["has_rewards"]):
    raise DemoError(f"{npz}: has_rewards={meta['has_rewards']} in the sidecar but rews is "
                    f"{'present' if 'rews' in arrays else 'absent'}")
  for key, dtype in (("obs", np.float32), ("acts", np.float32), ("rews", np.float32),
                     ("terminal", np.bool_), ("indices", np.int64)):
    if key in arrays and arrays[key].dtype != dtype:
      raise DemoError(f"{npz}: {key} is {arrays[key].dtype}, expected {np.dtype(dtype)}")
  t = _trajectories_from(arrays, npz)
  _check_trajectories(t, npz, _spec(task))
  if meta.get("num_trajectories", len(t.lengths)) != len(t.lengths):
    raise DemoError(f"{npz}: {len(t.lengths)} trajectories but the sidecar says "
                    f"{meta['num_trajectories']}")
  return t, meta


def load(task: str, path: str | os.PathLike | None = None,
         data_dir: str | os.PathLike | None = None) -> ExpertData:
  """``task``'s demos as device transitions, validated (see ``read_trajectories``).

  Returns ``ExpertData``: obs/next_obs float32 [N, obs_size], action float32 [N, act_size],
  done float32 [N], trajectory_returns float32 [n_traj], meta (the sidecar dict).
  """
  return ExpertData.from_trajectories(*read_trajectories(task, path, data_dir))


def _stats(x: np.ndarray) -> tuple[float, float]:
  x = np.asarray(x, np.float64)
  return float(x.mean()), float(x.std())


def _sidecar(t: Trajectories, meta: dict, where: Path) -> dict:
  """The sidecar for ``t``: the caller's ``meta`` plus the fields derived from the arrays."""
  spec = _spec(meta["task"])
  out = dict(meta)
  if not isinstance(out.get("solver"), dict):
    raise DemoError(f"{where}: meta needs 'solver', a dict of the solver settings used")
  if "random_returns" in out:
    out["random_returns"] = [float(r) for r in np.asarray(out["random_returns"]).ravel()]
    (out["random_return_mean"], out["random_return_std"]) = _stats(out["random_returns"])
    out["num_random_episodes"] = len(out["random_returns"])
  missing = [k for k in ("random_return_mean", "random_return_std", "num_random_episodes")
             if k not in out]
  if missing:
    raise DemoError(f"{where}: meta needs 'random_returns' or {missing}")
  if out["num_random_episodes"] < MIN_RANDOM_EPISODES:
    raise DemoError(f"{where}: {out['num_random_episodes']} random episodes, need >= "
                    f"{MIN_RANDOM_EPISODES}")
  derived = {
      "observation_size": spec.observation_size, "action_size": spec.action_size,
      "num_trajectories": len(t.lengths), "num_transitions": int(t.lengths.sum()),
      "num_terminal": int(t.terminal.sum()),
      "trajectory_lengths": {"min": int(t.lengths.min()), "max": int(t.lengths.max()),
                             "mean": float(t.lengths.mean())},
      "has_rewards": t.rews is not None,
  }
  if t.rews is not None:
    derived["expert_return_mean"], derived["expert_return_std"] = _stats(t.returns())
  elif not {"expert_return_mean", "expert_return_std"} <= set(out):
    raise DemoError(f"{where}: demos without rewards need expert_return_mean and "
                    "expert_return_std in meta")
  for key, value in derived.items():
    given = out.get(key, value)
    same = (isinstance(given, (int, float)) and math.isclose(given, value, rel_tol=1e-6,
                                                             abs_tol=1e-6)
            if isinstance(value, float) else given == value)
    if not same:
      raise DemoError(f"{where}: meta gives {key}={given!r} but the demos give {value!r}")
    out[key] = value
  if "git_commit" not in out:
    commit = provenance.git_commit()
    out["git_commit"] = None if commit == "unknown" else commit
  out["created"] = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
  out["format_version"] = FORMAT_VERSION
  out["sha256"] = checksum(t.arrays())
  return out


def _json_default(x):
  """numpy scalars and arrays in ``meta`` become JSON numbers and lists."""
  if isinstance(x, (np.generic, np.ndarray)):
    return x.tolist()
  raise TypeError(f"{type(x).__name__} is not JSON-serialisable")


def _atomic_write(path: Path, write) -> None:
  """Calls ``write(file)`` on a temp file next to ``path``, then renames it to ``path``.

  The temp file gets mode 0666 less the umask, as ``open`` would give ``path``
  (``tempfile.mkstemp``'s 0600 would keep other users from reading a shared file)."""
  path.parent.mkdir(parents=True, exist_ok=True)
  tmp = path.parent / f".{path.name}.{secrets.token_hex(8)}.tmp"
  fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
  try:
    with os.fdopen(fd, "wb") as f:
      write(f)
    os.replace(tmp, path)
  except BaseException:
    tmp.unlink(missing_ok=True)
    raise


def _refuse_existing(paths: Sequence[Path], overwrite: bool) -> None:
  for p in paths:
    if p.exists() and not overwrite:
      raise DemoExistsError(f"{p}: already exists (pass overwrite=True to replace it)")


def _canonical(t: Trajectories) -> Trajectories:
  return Trajectories(np.asarray(t.obs, np.float32), np.asarray(t.acts, np.float32),
                      None if t.rews is None else np.asarray(t.rews, np.float32),
                      np.asarray(t.terminal, bool), np.asarray(t.lengths, np.int64))


def save(path_npz: str | os.PathLike, trajectories: Trajectories, meta: dict,
         overwrite: bool = False) -> dict:
  """Writes ``trajectories`` to ``path_npz`` and its sidecar ``.json``, each atomically.

  ``meta`` must hold ``task``, ``solver`` (a dict) and either ``random_returns`` (>= 50
  episodes) or ``random_return_mean``, ``random_return_std`` and ``num_random_episodes``;
  ``expert_return_mean``/``_std`` too when the demos have no rewards (else they are
  computed, population std). ``git_commit`` defaults to ``provenance.git_commit()`` (None if
  unknown); other keys are kept. Arrays are stored as float32/bool/int64. The npz is
  replaced before the sidecar, so a crash in between shows as a checksum mismatch, never
  as wrong data. Returns the sidecar dict.
  """
  path = Path(path_npz)
  if path.suffix != ".npz":
    raise DemoError(f"{path}: demo files end in .npz")
  if "task" not in meta:
    raise DemoError(f"{path}: meta needs 'task'")
  spec = _spec(meta["task"])
  side = sidecar_path(path)
  _refuse_existing([path, side], overwrite)
  t = _canonical(trajectories)
  _check_trajectories(t, path, spec)
  sidecar = _sidecar(t, meta, path)
  try:
    text = json.dumps(sidecar, indent=2, sort_keys=True, allow_nan=False,
                      default=_json_default) + "\n"
  except (TypeError, ValueError) as e:
    raise DemoError(f"{path}: meta is not JSON-serialisable without NaN ({e})") from None
  _atomic_write(path, lambda f: np.savez_compressed(f, **t.arrays()))
  _atomic_write(side, lambda f: f.write(text.encode()))
  return sidecar


__all__ = [
    "DemoError", "DemoExistsError", "ExpertBatch", "ExpertData", "FORMAT_VERSION",
    "Trajectories", "UnknownDemoTaskError", "checksum", "data_root", "demo_path",
    "load", "read_meta", "read_trajectories", "sample", "save", "sidecar_path",
]
