"""The hashes a run records of the code, data and task recipe it ran: a folder's hash is git's
tree id of its files (checked against git itself on hand-made repositories), taken from the
files on disk, so a dirty or stale checkout gets the hash of what it runs; where a folder is
absent, an environment variable or None with the reason; the recipe hash is one per task
whatever the program."""

import hashlib
import json
import os
import shutil
import subprocess

import pytest

from cgail_jax import provenance
from cgail_jax.host import records
from cgail_jax.host.settings import resolve
from paper import programs

needs_git = pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")


def git(repo, *args):
  return subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True,
                        check=True).stdout.strip()


def make_repo(root):
  """A repository with a code folder: a nested package, an executable script, a symlink,
  and what .gitignore keeps out (bytecode, an empty folder git does not track)."""
  code = root / "cgail_jax"
  (code / "sub").mkdir(parents=True)
  (code / "__init__.py").write_text("")
  (code / "sub" / "b.py").write_text("x = 1\n")
  (code / "sub-a.py").write_text("# sorts between sub/ and sub.py as git sorts\n")
  (code / "sub.py").write_text("y = 2\n")
  (code / "run.sh").write_text("#!/bin/sh\n")
  (code / "run.sh").chmod(0o755)
  os.symlink("sub.py", code / "alias.py")
  (root / ".gitignore").write_text("__pycache__/\n*.tmp\n")
  git(root, "init", "-q")
  git(root, "-c", "user.name=t", "-c", "user.email=t@t", "add", "-A")
  git(root, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "c")
  (code / "__pycache__").mkdir()  # ignored by git, so by the hash
  (code / "__pycache__" / "sub.cpython-311.pyc").write_bytes(b"\0")
  (code / "scratch.tmp").write_text("ignored")
  (code / "empty").mkdir()
  return code


@needs_git
def test_a_clean_folder_hashes_to_gits_tree_id(tmp_path):
  code = make_repo(tmp_path)
  assert provenance.tree_hash(code) == git(tmp_path, "rev-parse", "HEAD:cgail_jax")


@needs_git
def test_a_dirty_folder_hashes_to_what_is_on_disk_not_to_head(tmp_path):
  code = make_repo(tmp_path)
  (code / "sub" / "b.py").write_text("x = 3\n")  # not committed: a dirty checkout
  (code / "new.py").write_text("")
  git(tmp_path, "add", "-A")  # what git would commit now
  staged = git(tmp_path, "write-tree")
  assert provenance.tree_hash(code) == git(tmp_path, "rev-parse", f"{staged}:cgail_jax")
  assert provenance.tree_hash(code) != git(tmp_path, "rev-parse", "HEAD:cgail_jax")


def test_without_the_folders_the_variable_or_none_with_why(tmp_path, monkeypatch):
  (tmp_path / "cgail_jax").mkdir()
  (tmp_path / "cgail_jax" / "a.py").write_text("")
  monkeypatch.delenv("CGAIL_DATA_HASH", raising=False)
  monkeypatch.setenv("CGAIL_CODE_HASH", "from-the-environment")  # the files win
  got = provenance.source_hashes(tmp_path)
  assert got["code_hash"] == provenance.tree_hash(tmp_path / "cgail_jax")
  assert got["data_hash"] is None
  assert got["hash_notes"] == {"data_hash": f"no data/ at {tmp_path} and $CGAIL_DATA_HASH unset"}
  monkeypatch.setenv("CGAIL_DATA_HASH", "abc123")
  got = provenance.source_hashes(tmp_path)
  assert got["data_hash"] == "abc123"
  assert got["hash_notes"] == {"data_hash": f"from $CGAIL_DATA_HASH: no data/ at {tmp_path}"}


def test_json_hash_is_of_the_settings_not_their_order():
  a = provenance.json_hash({"x": 1, "y": [1.0, float("inf")], "z": {"b": None, "a": "s"}})
  assert a == provenance.json_hash({"z": {"a": "s", "b": None}, "y": [1.0, float("inf")],
                                    "x": 1})
  assert a != provenance.json_hash({"x": 2, "y": [1.0, float("inf")],
                                    "z": {"b": None, "a": "s"}})
  text = json.dumps({"a": 1, "b": 2}, separators=(",", ":"))
  assert provenance.json_hash({"b": 2, "a": 1}) == hashlib.sha256(text.encode()).hexdigest()


@pytest.mark.parametrize("env", ["hopper", "halfcheetah"])
def test_every_program_of_a_task_shares_its_recipe_hash(env):
  """BC, DAgger, AIRL and the C-GAIL/GAIL program of reproduce.py run the task's recipes
  under the same demos, evaluation and seeds: one hash; another evaluation, another. The
  warm-started program runs another recipe (BC's policy to start): its own hash."""
  def hashes(args):
    return {p.name: provenance.json_hash(records.conditions_record(resolve(p.config)))
            for p in programs.plan(args)}
  same = hashes(programs.Args(env=env))
  warm = same.pop("cgail_warm")
  assert list(same) == ["cgail", "airl", "bc", "dagger"] and len(set(same.values())) == 1
  assert warm not in same.values()
  other = hashes(programs.Args(env=env, eval_episodes=32))
  assert other.pop("cgail_warm") != warm
  assert len(set(other.values())) == 1 and set(other.values()) != set(same.values())
