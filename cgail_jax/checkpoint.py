"""Saving and restoring pytrees with orbax, and the small JSON files beside them: the run
directory's checkpoints (``host.rundir``) and the experts (``data.experts``) alike."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

from cgail_jax import processes


class CheckpointError(ValueError):
  """A checkpoint that is missing or does not fit what it is restored into."""


def save_pytree(path: str | os.PathLike, tree: Any) -> None:
  """Writes ``tree`` (arrays as leaves) to the directory ``path``, replacing it.

  Leaves are stored flat, by position; zero-size arrays (MJX keeps some, e.g. ``act`` of
  a model without activations), which orbax refuses, are rebuilt from the template on
  restore. ``structure.txt`` records the tree's structure so a mismatch reads clearly.

  On several hosts every process must call it (the leaves are gathered from all of them,
  ``processes.to_host``); process 0 alone writes.
  """
  path = Path(path).absolute()
  leaves, treedef = jax.tree.flatten(processes.to_host(tree))
  if not processes.is_main():
    return
  payload = {f"{i:05d}": np.asarray(x) for i, x in enumerate(leaves) if np.size(x) > 0}
  checkpointer = ocp.StandardCheckpointer(**_this_process_only())
  checkpointer.save(path / "leaves", payload, force=True)
  checkpointer.wait_until_finished()
  (path / "structure.txt").write_text(_structure(leaves, treedef))


def _this_process_only() -> dict:
  """orbax options under which this process reads or writes alone: on several hosts, by
  default, orbax waits at barriers for every process."""
  if jax.process_count() == 1:
    return {}
  me = jax.process_index()
  return {"multiprocessing_options": ocp.options.MultiprocessingOptions(
      primary_host=me, active_processes={me})}


def _without_addresses(text: str) -> str:
  return re.sub(r" at 0x[0-9a-fA-F]+", "", text)


def _structure(leaves, treedef) -> str:
  """The tree's structure as text, without the memory addresses that some static fields
  print (MJX's ``Contact`` holds numpy wrappers whose repr is ``<... object at 0x...>``:
  with them, no MJX-task checkpoint matched the template of a new process)."""
  return _without_addresses(f"{len(leaves)}\n{treedef}\n")


def restore_pytree(path: str | os.PathLike, template: Any) -> Any:
  """Reads the directory ``path`` into the structure, shapes and dtypes of ``template``."""
  path = Path(path).absolute()
  if not (path / "structure.txt").is_file():
    raise CheckpointError(f"{path}: no checkpoint there")
  leaves, treedef = jax.tree.flatten(template)
  if _without_addresses((path / "structure.txt").read_text()) != _structure(leaves, treedef):
    raise CheckpointError(f"{path}: checkpoint holds a differently structured state "
                          f"(another algorithm, task or network size?)")
  abstract = {f"{i:05d}": jax.ShapeDtypeStruct(np.shape(x), _dtype(x))
              for i, x in enumerate(leaves) if np.size(x) > 0}
  try:
    payload = ocp.StandardCheckpointer(**_this_process_only()).restore(path / "leaves",
                                                                       abstract)
  except Exception as e:  # orbax raises several types for a mismatched tree
    first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    raise CheckpointError(f"{path}: does not match the expected structure ({first})") from e
  restored = [payload[f"{i:05d}"] if np.size(x) > 0 else np.zeros(np.shape(x), _dtype(x))
              for i, x in enumerate(leaves)]
  return jax.tree.unflatten(treedef, restored)


def _dtype(x) -> np.dtype:
  """A leaf's dtype without reading its value (a template spread over hosts has none here)."""
  return np.dtype(x.dtype) if hasattr(x, "dtype") else np.asarray(x).dtype


def write_json(path: str | os.PathLike, obj: Any) -> None:
  """Writes ``obj`` as indented JSON atomically (temp file, then rename)."""
  path = Path(path)
  tmp = path.with_suffix(path.suffix + ".tmp")
  tmp.write_text(json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n")
  os.replace(tmp, path)


def read_json(path: str | os.PathLike) -> Any:
  path = Path(path)
  if not path.is_file():
    raise CheckpointError(f"{path}: file not found")
  try:
    return json.loads(path.read_text())
  except json.JSONDecodeError as e:
    raise CheckpointError(f"{path}: not valid JSON ({e.msg} at line {e.lineno})") from e


def _json_default(x):
  if isinstance(x, (np.generic, np.ndarray)) or hasattr(x, "__array__"):
    return np.asarray(x).tolist()
  if isinstance(x, Path):
    return str(x)
  raise TypeError(f"not JSON serialisable: {type(x).__name__}")
