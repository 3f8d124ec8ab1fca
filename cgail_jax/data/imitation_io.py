"""Demonstrations in and out of HumanCompatibleAI ``imitation``'s two trajectory formats.

* ``"datasets"``: what imitation's ``serialize.save`` writes since v0.4.0 (1.x included),
  whatever the path's suffix: a directory made by HuggingFace ``datasets``'
  ``Dataset.save_to_disk`` (``data-*-of-*.arrow``, ``dataset_info.json``, ``state.json``)
  with one row per trajectory of T_i steps and the columns

    obs       list [T_i + 1] of list [obs_size] of float (the final observation included)
    acts      list [T_i] of list [act_size] of float
    infos     list [T_i] of str: each step's info dict, jsonpickle-encoded ("{}" for none)
    terminal  bool: the episode ended by termination, not by the time limit
    rews      list [T_i] of float; the column is absent when the rewards are unknown

  It needs the optional ``datasets`` package: ``pip install -e ".[imitation]"``.
* ``"npz"``: the legacy file of imitation < 0.4 (its ``types.save``), which 1.x still loads
  with a deprecation warning: the arrays of ``demos`` (see its docstring) plus ``infos``,
  an object array of dicts.

Without ``fmt``, an import reads a directory as datasets and a ``.npz`` (or any zip) file
as npz; an export writes npz to a path ending in ``.npz`` (not an existing directory) and a
datasets directory otherwise, its list features spelt as datasets < 4 spelt them, which
every version reads. ``infos`` are never decoded: jsonpickle, like pickle, can run code.
An import keeps ``terminal`` for real terminations only (``import_imitation``).
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import warnings
import zipfile
from pathlib import Path

import numpy as np

from cgail_jax import envs
from cgail_jax.data import demos
from cgail_jax.data.demos import DemoError, Trajectories

FORMATS = ("datasets", "npz")
EXTRA_HINT = 'pip install -e ".[imitation]"'
_ACCEPTED = ("accepted: a directory written by imitation's serialize.save (HuggingFace "
             "datasets: dataset_info.json, state.json, data-*.arrow) or a legacy imitation "
             ".npz file")
_DATASET_FILES = ("dataset_info.json", "state.json")
# Leading bytes of formats someone may hand us by mistake, named in the error.
_MAGIC = ((b"ARROW1", "an Arrow file"), (b"\x93NUMPY", "a .npy array"),
          (b"\x89HDF", "an HDF5 file"), (b"\x1f\x8b", "a gzip file"), (b"\x80", "a pickle"),
          (b"{", "a JSON file"))


class MissingExtraError(DemoError, ImportError):
  """The optional ``datasets`` package, which the datasets format needs, is not installed."""


def _require_datasets():
  try:
    import datasets  # noqa: PLC0415 -- optional, and slow to import
  except ImportError:
    raise MissingExtraError("imitation's datasets format needs the 'datasets' package: "
                            f"{EXTRA_HINT}") from None
  return datasets


def _checked_fmt(fmt: str | None, path: Path) -> str | None:
  if fmt is not None and fmt not in FORMATS:
    raise DemoError(f"{path}: unknown format {fmt!r}; formats: {', '.join(FORMATS)}")
  return fmt


def _is_dataset_dir(path: Path) -> bool:
  return all((path / name).is_file() for name in _DATASET_FILES)


def _describe_dir(path: Path) -> str:
  names = sorted(p.name + ("/" if p.is_dir() else "") for p in path.iterdir())
  if not names:
    return "an empty directory"
  more = f", ... ({len(names)} entries)" if len(names) > 6 else ""
  return f"a directory holding {', '.join(names[:6])}{more}"


def _describe_file(path: Path, head: bytes) -> str:
  if path.suffix == ".arrow" or head.startswith(b"\xff\xff\xff\xff"):
    return ("an Arrow file, one shard of a datasets directory: pass the directory "
            f"{path.parent}")
  for magic, name in _MAGIC:
    if head.startswith(magic):
      return name
  return f"a file of another format (suffix {path.suffix or 'none'!r}, starts {head!r})"


def _refuse_torch(path: Path, head: bytes) -> None:
  """A DemoError for a PyTorch file: ``torch.save`` writes a zip holding ``<name>/data.pkl``
  (a pickle, never opened here), or before torch 1.6 a bare pickle, named .pt or .pth."""
  torch = path.suffix in (".pt", ".pth")
  if not torch and head.startswith(b"PK\x03\x04"):
    try:
      with zipfile.ZipFile(path) as z:
        torch = any(n.rpartition("/")[2] == "data.pkl" for n in z.namelist())
    except (zipfile.BadZipFile, OSError):
      pass  # the npz reader names what is wrong with it
  if torch:
    raise DemoError(f"{path}: a PyTorch file (torch.save), not trajectories; {_ACCEPTED}")


def _detect(path: Path) -> str:
  """The format of an existing ``path``, or a DemoError saying what it is instead."""
  if path.is_dir():
    return "datasets"
  if not path.exists():
    raise DemoError(f"{path}: no such demo file or directory")
  with open(path, "rb") as f:
    head = f.read(8)
  if path.suffix == ".npz" or head.startswith(b"PK\x03\x04"):
    return "npz"  # a broken .npz gets the npz reader's own message, a torch zip its own
  _refuse_torch(path, head)  # a pre-zip torch.save pickle named .pt or .pth
  raise DemoError(f"{path}: {_describe_file(path, head)}; {_ACCEPTED}")


def _ragged(column, depth: int, name: str, where: Path) -> tuple[np.ndarray, np.ndarray]:
  """A list column (one list per trajectory) as (values, row lengths).

  depth 1 (``rews``): values [sum(len_i)]; depth 2 (``obs``, ``acts``): values
  [sum(len_i), width], every inner list of one width. Row lengths are int64 [n_rows].
  """
  import pyarrow as pa  # noqa: PLC0415 -- comes with datasets
  import pyarrow.compute as pc  # noqa: PLC0415
  arr = column.combine_chunks()
  lengths = rows = width = None
  for level in range(depth):
    if isinstance(arr, pa.ExtensionArray):  # datasets' ArrayND features
      arr = arr.storage
    if not (pa.types.is_list(arr.type) or pa.types.is_large_list(arr.type)
            or pa.types.is_fixed_size_list(arr.type)):
      raise DemoError(f"{where}: column {name} is {column.type}, expected "
                      f"{'lists of lists' if depth == 2 else 'lists'} of numbers")
    if arr.null_count:
      raise DemoError(f"{where}: column {name} has {arr.null_count} missing (null) entries")
    n = pc.list_value_length(arr).to_numpy(zero_copy_only=False).astype(np.int64)
    if level == 0:
      lengths = n
    else:
      if n.size and np.any(n != n[0]):
        widths = sorted(set(n.tolist()))[:4]
        raise DemoError(f"{where}: column {name} has rows of widths {widths}")
      rows, width = len(n), int(n[0]) if n.size else 0
    arr = arr.flatten()
  if not (pa.types.is_floating(arr.type) or pa.types.is_integer(arr.type)) or arr.null_count:
    raise DemoError(f"{where}: column {name} is {column.type}, expected numbers without nulls")
  values = arr.to_numpy(zero_copy_only=False)
  return (values.reshape(rows, width) if depth == 2 else values), lengths


def _read_datasets(path: Path) -> Trajectories:
  if not path.is_dir():
    raise DemoError(f"{path}: the datasets format is a directory; {_ACCEPTED}")
  if (path / "dataset_dict.json").is_file():
    splits = sorted(p.name for p in path.iterdir() if p.is_dir())
    raise DemoError(f"{path}: a datasets DatasetDict (splits {splits}), not the one Dataset "
                    "imitation's serialize.save writes: pass one split's directory")
  if not _is_dataset_dir(path):
    raise DemoError(f"{path}: not a demo set, {_describe_dir(path)}; {_ACCEPTED}")
  datasets = _require_datasets()
  try:
    table = datasets.load_from_disk(str(path)).with_format("arrow")[:]
  except Exception as e:  # noqa: BLE001 -- bad JSON, a missing shard, bad Arrow, ...
    first_line = (str(e).splitlines() or [""])[0]
    raise DemoError(f"{path}: not a readable datasets directory ({type(e).__name__}: "
                    f"{first_line})") from None
  columns = table.column_names
  missing = [c for c in ("obs", "acts", "terminal") if c not in columns]
  if missing:
    raise DemoError(f"{path}: a dataset without columns {missing} (has {columns}); "
                    "imitation's trajectories have obs, acts, infos, terminal and rews")
  if table.num_rows == 0:
    raise DemoError(f"{path}: a dataset with no trajectories")
  obs, obs_rows = _ragged(table["obs"], 2, "obs", path)
  acts, lengths = _ragged(table["acts"], 2, "acts", path)
  rews, rews_rows = (_ragged(table["rews"], 1, "rews", path) if "rews" in columns
                     else (None, lengths))
  for name, got, want, rule in (("obs", obs_rows, lengths + 1, "T + 1"),
                                ("rews", rews_rows, lengths, "T")):
    bad = np.flatnonzero(got != want)
    if bad.size:
      i = int(bad[0])
      raise DemoError(f"{path}: trajectory {i} has {got[i]} {name} rows and {lengths[i]} "
                      f"actions; need {rule} for T actions")
  terminal = table["terminal"]
  if str(terminal.type) != "bool" or terminal.null_count:
    raise DemoError(f"{path}: column terminal is {terminal.type}, expected bool per row")
  return Trajectories(obs, acts, rews, terminal.to_numpy(), lengths)


def _read_npz(path: Path) -> Trajectories:
  if path.is_dir():
    raise DemoError(f"{path}: a directory, not an npz file; {_ACCEPTED}")
  if path.is_file():
    with open(path, "rb") as f:
      _refuse_torch(path, f.read(8))
  arrays = demos._open_npz(path)
  if "terminal" in arrays and arrays["terminal"].dtype.kind not in "bui":
    raise DemoError(f"{path}: terminal is {arrays['terminal'].dtype}, expected bool")
  return demos._trajectories_from(arrays, path)


def _time_limit_terminals(t: Trajectories, task: str, time_limit: int | None,
                          where: Path) -> Trajectories:
  """``t`` with the terminal flags of time-limit truncations cleared, and a warning that
  says how many. imitation's rollouts (``rollout.generate_trajectories``) flag every done
  ``terminal``, the time limit's too: on a task that never terminates every flag is one;
  elsewhere one on a trajectory of exactly ``time_limit`` steps is taken as the limit (a fall
  on the last step reads the same)."""
  if time_limit is None:
    return t
  spec = envs.task_spec(task)
  truncated = t.terminal & (True if spec.never_terminates else t.lengths == time_limit)
  n = int(truncated.sum())
  if n:
    why = (f"{task} never terminates" if spec.never_terminates
           else f"they end at the time limit, {time_limit} steps")
    warnings.warn(f"{where}: {n} of {len(t.lengths)} trajectories flagged terminal taken as "
                  f"time-limit truncations ({why}; imitation flags every done terminal); "
                  "time_limit=None keeps the flags", stacklevel=3)
  return t._replace(terminal=t.terminal & ~truncated)


def import_imitation(path: str | os.PathLike, task: str, *, fmt: str | None = None,
                     time_limit: int | None = envs.EPISODE_LENGTH) -> Trajectories:
  """Reads trajectories that ``imitation`` saved (either format, see the module) for ``task``.

  ``rews`` may be absent: then ``Trajectories.rews`` is None, and ``demos.save`` needs the
  expert return statistics in ``meta``. Values are cast to float32 (obs [sum(T_i + 1),
  obs_size], acts [sum(T_i), act_size], rews [sum(T_i)]) and terminal to bool [n_traj];
  shapes, lengths and finiteness are checked against the task. ``terminal`` is kept only for
  real terminations: on a task that never terminates (``envs.TaskSpec.never_terminates``)
  none is, and a trajectory of exactly ``time_limit`` steps is taken as truncated, with a
  warning naming how many flags changed; ``time_limit=None`` keeps the file's flags.
  """
  spec = demos._spec(task)
  path = Path(path)
  fmt = _checked_fmt(fmt, path) or _detect(path)
  t = _read_datasets(path) if fmt == "datasets" else _read_npz(path)
  t = demos._canonical(t)
  demos._check_trajectories(t, path, spec)
  return _time_limit_terminals(t, task, time_limit, path)


def _respell_lists(features):
  """datasets >= 4 writes a list feature as ``"_type": "List"``; datasets 2.x and 3.x, which
  imitation 1.0.1 allows too, fail on that and read only ``"Sequence"``, which later
  versions still read as a list."""
  if isinstance(features, dict):
    return {k: "Sequence" if (k, v) == ("_type", "List") else _respell_lists(v)
            for k, v in features.items()}
  return features


def _readable_by_old_datasets(directory: Path) -> None:
  """Respells the features in a saved dataset's ``dataset_info.json`` and in each Arrow
  shard's schema metadata (datasets 2.x parses both)."""
  import pyarrow as pa  # noqa: PLC0415 -- comes with datasets
  info_path = directory / "dataset_info.json"
  info = json.loads(info_path.read_text())
  info["features"] = _respell_lists(info.get("features"))
  info_path.write_text(json.dumps(info, indent=2) + "\n")
  for shard in sorted(directory.glob("data-*.arrow")):
    table = pa.ipc.open_stream(shard.read_bytes()).read_all()  # in memory: shard is rewritten
    metadata = dict(table.schema.metadata or {})
    if b"huggingface" not in metadata:
      continue
    hf = json.loads(metadata[b"huggingface"])
    hf["info"]["features"] = _respell_lists(hf["info"].get("features"))
    metadata[b"huggingface"] = json.dumps(hf).encode()
    table = table.replace_schema_metadata(metadata)
    with pa.OSFile(str(shard), "wb") as sink, pa.ipc.new_stream(sink, table.schema) as writer:
      writer.write_table(table)


def _write_datasets(t: Trajectories, out: Path) -> None:
  """``t`` as imitation's datasets directory, built in a sibling and renamed into place."""
  datasets = _require_datasets()
  if out.exists() and not _is_dataset_dir(out):
    raise DemoError(f"{out}: exists and is not a datasets directory; not replacing it")
  # Per-trajectory numpy arrays, as imitation hands them to Dataset.from_dict, so that
  # datasets infers the same features (float32 lists, a bool, string lists).
  columns = {"obs": np.split(t.obs, np.cumsum(t.lengths + 1)[:-1]),
             "acts": np.split(t.acts, t.indices),
             "infos": [["{}"] * int(n) for n in t.lengths],  # jsonpickle's encoding of {}
             "terminal": t.terminal.tolist()}
  if t.rews is not None:
    columns["rews"] = np.split(t.rews, t.indices)
  dataset = datasets.Dataset.from_dict(columns)
  out.parent.mkdir(parents=True, exist_ok=True)
  # save_to_disk makes the directory itself, mode 0777 less the umask (mkdtemp: 0700).
  tmp = out.parent / f".{out.name}.{secrets.token_hex(8)}.tmp"
  old = out.parent / f".{out.name}.{secrets.token_hex(8)}.old" if out.exists() else None
  try:
    dataset.save_to_disk(str(tmp))
    _readable_by_old_datasets(tmp)
    if old is not None:
      os.rename(out, old)
    os.rename(tmp, out)
  except BaseException:
    shutil.rmtree(tmp, ignore_errors=True)
    if old is not None and old.exists() and not out.exists():
      os.rename(old, out)
    raise
  if old is not None:
    shutil.rmtree(old)


def export_imitation(trajectories_or_task: Trajectories | str, out_path: str | os.PathLike,
                     *, data_dir: str | os.PathLike | None = None, fmt: str | None = None,
                     infos: bool = True, overwrite: bool = False) -> Path:
  """Writes trajectories (no sidecar) for imitation's ``serialize.load``; returns the path.

  ``fmt`` defaults by the path: a ``.npz`` that is not a directory -> the legacy npz, else a
  datasets directory (what imitation 1.x writes itself and loads without a deprecation
  warning). Given a task name, its shipped demos are read (and validated) first. ``infos``
  is for the npz: an object array of empty dicts, which imitation's npz loader needs
  (reading it back then needs ``allow_pickle=True``); the datasets directory always has its
  infos column, which imitation's reader indexes.
  """
  out = Path(out_path)
  fmt = _checked_fmt(fmt, out) or ("npz" if out.suffix == ".npz" and not out.is_dir()
                                   else "datasets")
  if isinstance(trajectories_or_task, str):
    t, _ = demos.read_trajectories(trajectories_or_task, data_dir=data_dir)
  else:
    t = demos._canonical(trajectories_or_task)
  demos._refuse_existing([out], overwrite)
  if fmt == "datasets":
    _write_datasets(t, out)
    return out
  if out.is_dir():
    raise DemoError(f"{out}: a directory; the npz format is a file")
  arrays = t.arrays()
  if infos:
    arrays["infos"] = np.full(len(t.acts), {}, dtype=object)
  demos._atomic_write(out, lambda f: np.savez_compressed(f, **arrays))
  return out


__all__ = ["FORMATS", "MissingExtraError", "export_imitation", "import_imitation"]
