"""The hash of one task's own data: its demos, their sidecar and its expert.

A run records ``data_hash``, git's tree id of all of data/ (``cgail_jax.provenance``), so
shipping another task's files changes it for every task. A task's rows compare
``task_data_hash`` instead: the files that task reads, hashed the same way whether they are
read from disk (the tree is written beside the data the run read) or from git's objects
(a run whose data/ was an older commit's: its recorded ``data_hash`` names that tree).
"""

from __future__ import annotations

import hashlib
import subprocess
from pathlib import Path

from cgail_jax import envs, provenance

ROOT = Path(__file__).resolve().parents[2]


def task_paths(task: str) -> tuple[str, ...]:
  """The paths under data/ whose files are ``task``'s (a folder stands for all under it)."""
  name = envs.file_name(task)
  return f"demos/{name}.npz", f"demos/{name}.json", f"experts/{name}"


def _digest(entries: list[tuple[str, str]]) -> str:
  """sha1 over the sorted (path under data/, git blob id) pairs."""
  text = "".join(f"{path}\0{blob}\n" for path, blob in sorted(entries))
  return hashlib.sha1(text.encode()).hexdigest()


def _blob(path: Path) -> str:
  """git's blob id of the file at ``path`` (as ``provenance.tree_hash`` computes it)."""
  return provenance._git_object(b"blob", path.read_bytes()).hex()


def _tracked(path: Path) -> bool:
  """Whether git would hold ``path``: what ``provenance.tree_hash`` leaves out, this does."""
  return not (set(path.parts) & provenance._IGNORED_DIRS
              or path.name.endswith(provenance._IGNORED_SUFFIXES))


def hash_from_disk(task: str, data: Path) -> str | None:
  """``task``'s data hash from the files under ``data``; None where it has none of them."""
  entries = []
  for rel in task_paths(task):
    path = data / rel
    if path.is_file():
      entries.append((rel, _blob(path)))
    elif path.is_dir():
      entries += [(p.relative_to(data).as_posix(), _blob(p)) for p in sorted(path.rglob("*"))
                  if p.is_file() and _tracked(p.relative_to(data))]
  return _digest(entries) if entries else None


def hash_from_git(task: str, tree: str, repo: Path = ROOT) -> str | None:
  """``task``'s data hash from git tree ``tree`` (a recorded ``data_hash``) in ``repo``;
  None where git or the tree is not there, or the tree has none of the task's files."""
  try:
    out = subprocess.run(["git", "ls-tree", "-r", tree, "--", *task_paths(task)], cwd=repo,
                         capture_output=True, text=True, check=True).stdout
  except (OSError, subprocess.CalledProcessError):
    return None
  entries = []
  for line in out.splitlines():
    meta, path = line.split("\t", 1)
    entries.append((path, meta.split()[2]))
  return _digest(entries) if entries else None


def task_data_hash(task: str, data_hash: str, data: Path = ROOT / "data",
                   repo: Path = ROOT) -> tuple[str | None, str | None]:
  """(``task``'s data hash for a run that recorded ``data_hash``, why it is None): from the
  files under ``data`` where they are that tree, else from git's copy of it."""
  if data.is_dir() and provenance.tree_hash(data) == data_hash:
    got = hash_from_disk(task, data)
    return got, None if got else f"{data} has none of {task}'s files"
  got = hash_from_git(task, data_hash, repo)
  return got, None if got else (f"data_hash {data_hash[:7]} is not the files under {data} "
                                "and git has no such tree with the task's files")
