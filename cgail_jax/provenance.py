"""Which code made a file: the checkout's commit, recorded by every run, demo set and
benchmark, and the hashes of the code, data and recipe a run ran."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
from pathlib import Path


def git_commit() -> str:
  """The checkout's commit (with ``-dirty`` if it has changes), or ``unknown``.

  The environment variable ``CGAIL_GIT_COMMIT``, when set, wins: a copy of the tree shipped
  to a GPU machine has no ``.git`` or a stale one (seen there: a ``.git`` one session old).
  """
  root = Path(__file__).resolve().parents[1]
  if os.environ.get("CGAIL_GIT_COMMIT"):
    return os.environ["CGAIL_GIT_COMMIT"]
  try:
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                          text=True, check=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                           cwd=root, capture_output=True, text=True).stdout.strip()
    return head + ("-dirty" if dirty else "")
  except (OSError, subprocess.CalledProcessError):
    return "unknown"


# The folders whose files a run's results depend on, with the variable that can name their
# hash where the files are not there to hash.
SOURCE_DIRS = {"code_hash": ("cgail_jax", "CGAIL_CODE_HASH"),
               "data_hash": ("data", "CGAIL_DATA_HASH")}
# What .gitignore leaves out of those folders, so that a clean checkout's hash is git's.
_IGNORED_DIRS = {"__pycache__", ".pytest_cache"}
_IGNORED_SUFFIXES = (".pyc", ".tmp", ".whl", ".egg-info")


def tree_hash(folder: Path) -> str:
  """git's tree id of the files under ``folder`` as they are on disk (what ``git rev-parse
  HEAD:<folder>`` prints on a clean checkout), computed without git, so it is the hash of
  the code that runs on a dirty checkout or a copy with a stale or no ``.git``. Ignored
  (``_IGNORED_DIRS``, ``_IGNORED_SUFFIXES``) and empty folders are left out, as git does."""
  entries = []
  for p in folder.iterdir():
    if p.name in _IGNORED_DIRS or p.name.endswith(_IGNORED_SUFFIXES):
      continue
    if p.is_symlink():
      mode, sha = b"120000", _git_object(b"blob", os.readlink(p).encode())
    elif p.is_dir():
      if not any(p.iterdir()):
        continue
      mode, sha = b"40000", bytes.fromhex(tree_hash(p))
    else:
      mode = b"100755" if p.stat().st_mode & 0o100 else b"100644"
      sha = _git_object(b"blob", p.read_bytes())
    # git orders a tree's entries by name, a folder's as if it ended in "/"
    entries.append((p.name.encode() + (b"/" if mode == b"40000" else b""), mode, p.name, sha))
  body = b"".join(mode + b" " + name.encode() + b"\0" + sha
                  for _, mode, name, sha in sorted(entries))
  return _git_object(b"tree", body).hex()


def _git_object(kind: bytes, body: bytes) -> bytes:
  return hashlib.sha1(kind + b" %d\0" % len(body) + body).digest()


def source_hashes(root: Path | None = None) -> dict:
  """``{"code_hash": ..., "data_hash": ...}``: ``tree_hash`` of the checkout's cgail_jax/
  and data/ (``root``: default, this checkout), else the environment variable of
  ``SOURCE_DIRS`` where the folder is absent, else None; ``hash_notes`` says, for each hash
  that is not the files', where it came from or why it is None."""
  root = Path(__file__).resolve().parents[1] if root is None else Path(root)
  out, notes = {}, {}
  for key, (folder, variable) in SOURCE_DIRS.items():
    if (root / folder).is_dir():
      out[key] = tree_hash(root / folder)
    elif os.environ.get(variable):
      out[key] = os.environ[variable]
      notes[key] = f"from ${variable}: no {folder}/ at {root}"
    else:
      out[key] = None
      notes[key] = f"no {folder}/ at {root} and ${variable} unset"
  return {**out, "hash_notes": notes}


def json_hash(record) -> str:
  """sha256 of ``record`` as canonical JSON (sorted keys, no spaces; inf as ``Infinity``, as
  config.json writes it): the same settings give the same hash whatever their order."""
  text = json.dumps(record, sort_keys=True, separators=(",", ":"), default=str)
  return hashlib.sha256(text.encode()).hexdigest()
