"""Which code made a file: the checkout's commit, recorded by every run, demo set and
benchmark."""

from __future__ import annotations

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
