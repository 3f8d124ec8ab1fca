"""The results tree Table 1 is made from: its layout, the types it loads into, the loaders.

Layout (written by ``experiments/reproduce.py``)::

    <results>/<task>/run.json               provenance (optional)
    <results>/<task>/reference.json         random and expert return, mean and std
    <results>/<task>/<method>/eval.json     per-seed final mean evaluation returns
    <results>/<task>/<method>/curves.csv    seed,env_steps,wall_s,return (optional)

Every loader raises with one line naming the file and what is wrong in it.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from cgail_jax.data import scores

# table order after Random and Expert; the warm-started rows (reproduce.py's extra program,
# from BC's policy) last, apart from the paper's
METHODS = ("cgail", "gail", "bc", "airl", "dagger", "cgail_warm", "gail_warm")
WARM_METHODS = ("cgail_warm", "gail_warm")
K_METHODS = ("cgail", "cgail_warm")  # rows of one controller gain k each
TASK_ORDER = ("ant", "halfcheetah", "hopper", "swimmer", "walker2d")
TASK_NAMES = {"ant": "Ant", "halfcheetah": "Half Cheetah", "hopper": "Hopper",
              "swimmer": "Swimmer", "walker2d": "Walker2d"}
CURVE_COLUMNS = ("seed", "env_steps", "wall_s", "return")
TABLE_NAME, FIGURE_NAME = "table1.md", "figure1.png"
CUT_MARK = " †"  # beside a cell or legend entry whose run a time limit stopped early
# What a row records of the code, data and task recipe it ran; a task's rows must share them
# what a task's rows must share: the code, the task's own data (its demos and expert, not
# all of data/: another task's files change that; paper.task_data) and the recipe
HASH_KEYS = ("code_hash", "task_data_hash", "recipe_hash")


class Reference(NamedTuple):
  random_mean: float
  random_std: float
  expert_mean: float
  expert_std: float


class Curves(NamedTuple):
  """curves.csv, one row per seed per evaluation; every field is [N]."""
  seed: np.ndarray       # int64
  env_steps: np.ndarray  # int64
  wall_s: np.ndarray     # float64
  returns: np.ndarray    # float64, raw


class MethodResult(NamedTuple):
  name: str              # directory name, e.g. "cgail_k1"
  method: str            # one of METHODS
  k: float | None        # the controller gain, C-GAIL's rows only (K_METHODS)
  label: str             # what the tables and legend show
  seeds: np.ndarray      # int64 [S]
  returns: np.ndarray    # float64 [S], per-seed final mean evaluation return
  curves: Curves | None  # None where curves.csv is absent
  program: str | None = None  # eval.json's: the run.json program that made it
  cut: tuple[int, int] | None = None
  """(evaluations in curves.csv, chunks its program asked for) where the run stopped
  before its last chunk (a time limit), from run.json; None: it ran them all, or unknown."""
  hashes: dict | None = None  # HASH_KEYS -> str or None (see hash_notes); None: none recorded
  commit: str | None = None   # eval.json's: the commit its run's last session ran
  hash_notes: dict | None = None  # why a hash is None
  chunks_done: int | None = None  # eval.json's (None: older rows, counted from curves.csv)


class TaskResults(NamedTuple):
  task: str
  reference: Reference
  methods: dict[str, MethodResult]  # in table order
  run: dict | None                  # run.json, if present
  refused: tuple[str, ...] = ()     # one line per row left out by ``accept``
  hashes: dict | None = None        # the hashes of the rows kept (None: none recorded)
  recipe_hashes: dict | None = None  # recipe_group -> the recipe_hash its rows kept share


def mark(m: MethodResult) -> str:
  """``CUT_MARK`` for a run stopped before its last chunk, else nothing."""
  return CUT_MARK if m.cut else ""


def _read_json(path: Path) -> dict:
  if not path.is_file():
    raise FileNotFoundError(f"{path}: missing")
  try:
    data = json.loads(path.read_text())
  except (json.JSONDecodeError, UnicodeDecodeError) as e:
    raise ValueError(f"{path}: not valid JSON ({e})") from None
  if not isinstance(data, dict):
    raise ValueError(f"{path}: expected a JSON object, got {type(data).__name__}")
  return data


def _finite(value, what: str, path: Path) -> float:
  if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
    raise ValueError(f"{path}: {what} must be a finite number, got {value!r}")
  return float(value)


def load_reference(path: Path) -> Reference:
  data = _read_json(path)
  ref = Reference(*(_finite(data.get(f), f, path) for f in
                    ("random_return_mean", "random_return_std",
                     "expert_return_mean", "expert_return_std")))
  if ref.expert_mean == ref.random_mean:
    raise ValueError(f"{path}: expert and random return means are equal ({ref.expert_mean}); "
                     "the normalised score is undefined")
  return ref


def normalize(ref: Reference, returns) -> np.ndarray:
  """float64 [...] -> float64 [...]: 0 at the random mean, 1 at the expert mean."""
  return scores.normalized_score(
      np.asarray(returns, np.float64),
      {"random_return_mean": ref.random_mean, "expert_return_mean": ref.expert_mean})


def load_curves(path: Path, seeds: np.ndarray) -> Curves:
  """Reads curves.csv; its seeds must be eval.json's ``seeds``."""
  with path.open(newline="") as f:
    reader = csv.DictReader(f)
    missing = [c for c in CURVE_COLUMNS if c not in (reader.fieldnames or ())]
    if missing:
      raise ValueError(f"{path}: lacks columns {missing}; expected {','.join(CURVE_COLUMNS)}")
    try:
      rows = [(int(r["seed"]), int(r["env_steps"]), float(r["wall_s"]), float(r["return"]))
              for r in reader]
    except (TypeError, ValueError) as e:
      raise ValueError(f"{path}: line {reader.line_num}: {e}") from None
  if not rows:
    raise ValueError(f"{path}: no rows")
  cols = list(zip(*rows))
  curves = Curves(np.array(cols[0], np.int64), np.array(cols[1], np.int64),
                  np.array(cols[2], np.float64), np.array(cols[3], np.float64))
  if not np.isfinite(curves.returns).all():
    raise ValueError(f"{path}: non-finite returns")
  if len(set(zip(cols[0], cols[1]))) != len(rows):
    raise ValueError(f"{path}: a (seed, env_steps) pair appears twice")
  if set(cols[0]) != set(seeds.tolist()):
    raise ValueError(f"{path}: seeds {sorted(set(cols[0]))} differ from eval.json's "
                     f"{sorted(seeds.tolist())}")
  return curves


def load_method(method_dir: Path) -> MethodResult:
  path = method_dir / "eval.json"
  data = _read_json(path)
  method, label = data.get("method"), data.get("label")
  if method not in METHODS:
    raise ValueError(f"{path}: method must be one of {', '.join(METHODS)}, got {method!r}")
  k = _finite(data.get("k"), "k", path) if method in K_METHODS else None
  if not isinstance(label, str) or not label:
    raise ValueError(f"{path}: label must be a non-empty string, got {label!r}")
  seeds, returns = data.get("seeds"), data.get("returns")
  if (not isinstance(seeds, list) or not seeds
      or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
      or len(set(seeds)) != len(seeds)):
    raise ValueError(f"{path}: seeds must be a non-empty list of distinct integers, got {seeds!r}")
  if not isinstance(returns, list) or len(returns) != len(seeds):
    raise ValueError(f"{path}: returns must be a list with one entry per seed ({len(seeds)})")
  returns = np.array([_finite(r, "every return", path) for r in returns])
  seeds = np.array(seeds, np.int64)
  curves_path = method_dir / "curves.csv"
  curves = load_curves(curves_path, seeds) if curves_path.is_file() else None
  hashes = None
  if any(key in data for key in HASH_KEYS):
    hashes = {key: data.get(key) for key in HASH_KEYS}
    if not all(h is None or (isinstance(h, str) and h) for h in hashes.values()):
      raise ValueError(f"{path}: {', '.join(HASH_KEYS)} must be strings or null, got {hashes}")
  return MethodResult(method_dir.name, method, k, label, seeds, returns, curves,
                      data.get("program"), hashes=hashes, commit=data.get("commit"),
                      hash_notes=data.get("hash_notes"), chunks_done=data.get("chunks_done"))


def method_order(m: MethodResult) -> tuple:
  return METHODS.index(m.method), m.k if m.k is not None else 0.0, m.name


BEST_WARM = "cgail_warm_best"  # the tables' one warm-started C-GAIL row: each task's best k
BEST_WARM_LABEL = "C-GAIL (best k), warm-started from BC"


def best_warm(tr: TaskResults) -> TaskResults:
  """``tr`` with its warm-started C-GAIL rows (one per k) as one: the k whose seeds' mean
  final return is highest (on a tie the smaller k), the row a user would pick. It is chosen
  on the runs it reports, so it flatters; the paper's rows are left as they are."""
  warm = [m for m in tr.methods.values() if m.method == "cgail_warm"]
  if not warm:
    return tr
  best = max(warm, key=lambda m: (float(np.mean(m.returns)), -m.k))
  kept = [m for m in tr.methods.values() if m.method != "cgail_warm"]
  kept.append(best._replace(name=BEST_WARM, label=BEST_WARM_LABEL))
  return tr._replace(methods={m.name: m for m in sorted(kept, key=method_order)})


def task_order(task: str) -> tuple:
  return (TASK_ORDER.index(task), "") if task in TASK_ORDER else (len(TASK_ORDER), task)


def load_task(task_dir: Path) -> TaskResults:
  """Every non-hidden subdirectory of ``task_dir`` is a method and must hold an eval.json."""
  reference = load_reference(task_dir / "reference.json")
  run_path = task_dir / "run.json"
  run = _read_json(run_path) if run_path.exists() else None
  found = [load_method(d) for d in sorted(task_dir.iterdir())
           if d.is_dir() and not d.name.startswith((".", "_"))]
  found = [m._replace(cut=_cut(m, run)) for m in found]
  methods = {m.name: m for m in sorted(found, key=method_order)}
  kept, refused, hashes, recipes = accept(task_dir.name, methods)
  return TaskResults(task_dir.name, reference, kept, run, refused, hashes, recipes)


def recipe_group(m: MethodResult) -> str:
  """The recipe a row ran under: "warm" for the warm-started rows (``WARM_METHODS``, whose
  recipe starts from BC's policy), "scratch" for every other row of the task."""
  return "warm" if m.method in WARM_METHODS else "scratch"


def accept(task: str, methods: dict[str, MethodResult]
           ) -> tuple[dict[str, MethodResult], tuple[str, ...], dict | None, dict | None]:
  """(the rows kept, one line per row refused, their hashes, ``recipe_group`` -> the
  recipe_hash its rows kept share): a task's rows are taken together only where they ran
  the same code and data, and each the same task recipe as the rows of its group
  (``HASH_KEYS``): the warm-started rows ran another recipe by design, so they are held to
  their own.

  The first row in table order that recorded hashes (C-GAIL's, where it did) is the
  task's, and the first of each group its group's; a row whose code or data hash differs
  from the task's, or whose recipe hash from its group's, or that recorded none, is
  refused. Where no row recorded any (rows from before the hashes), all are kept and the
  hashes are None."""
  rows = list(methods.values())
  ref = next((m for m in rows if m.hashes is not None), None)
  if ref is None:
    return methods, (), None, None
  groups = {}  # recipe_group -> its first row that recorded hashes
  for m in rows:
    if m.hashes is not None:
      groups.setdefault(recipe_group(m), m)
  kept, refused = {}, []
  for m in rows:
    if m.hashes is None:
      refused.append(f"refused {task}/{m.name}: it recorded no hashes (made before them), "
                     f"so it cannot be checked against {ref.name}'s")
      continue
    against = {k: groups[recipe_group(m)] if k == "recipe_hash" else ref for k in HASH_KEYS}
    differ = [f"{k} {_short(m.hashes[k])}, not {r.name}'s {_short(r.hashes[k])}"
              for k, r in against.items() if m.hashes[k] != r.hashes[k]]
    if differ:
      refused.append(f"refused {task}/{m.name}: {'; '.join(differ)} (a task's rows must "
                     "share code, data and recipe)")
    else:
      kept[m.name] = m
  recipes = {g: first.hashes["recipe_hash"] for g, first in groups.items()
             if any(recipe_group(m) == g for m in kept.values())}
  return kept, tuple(refused), ref.hashes, recipes


def _short(h: str | None) -> str:
  return "null" if h is None else h[:12]


def _cut(m: MethodResult, run: dict | None) -> tuple[int, int] | None:
  """``MethodResult.cut``: its program's chunks (run.json) against the chunks done (its
  eval.json's; rows from before it recorded them: the evaluations in curves.csv, one per
  chunk then)."""
  config = ((run or {}).get("programs", {}).get(m.program) or {}).get("config") or {}
  chunks = config.get("chunks")
  if not isinstance(chunks, int) or isinstance(chunks, bool):
    return None
  if isinstance(m.chunks_done, int):
    done = m.chunks_done
  elif m.curves is not None:
    done = len(np.unique(m.curves.env_steps))
  else:
    return None
  return (done, chunks) if done < chunks else None


def _json_keys(path: Path) -> set[str]:
  """The top-level keys of a JSON object file; empty if it is absent or not one."""
  try:
    data = json.loads(path.read_text())
  except (OSError, ValueError):
    return set()
  return set(data) if isinstance(data, dict) else set()


def is_task_tree(d: Path) -> bool:
  """Whether folder ``d`` is a task tree, known by what it holds: a reference.json, a run.json
  of reproduce.py (with ``programs``), or a method folder whose eval.json is a row (with
  ``method``). The eval.json of a run.py run directory (with ``runs``) does not make one."""
  return ((d / "reference.json").exists() or "programs" in _json_keys(d / "run.json")
          or any("method" in _json_keys(e) for e in d.glob("*/eval.json")))


def why_not_a_task(d: Path) -> str:
  """Why folder ``d``, not a task tree, is not one, and what it holds instead."""
  subdirs = sorted(s for s in d.iterdir() if s.is_dir() and not s.name.startswith((".", "_")))
  runs = [s.name for s in subdirs if (s / "config.json").is_file()]
  trees = [s.name for s in subdirs if is_task_tree(s)]
  why = "not a task tree (no reference.json, reproduce.py run.json or method eval.json)"
  if runs:
    why += f"; holds run.py run directories ({', '.join(runs[:2])}{' ...' * (len(runs) > 2)})"
  if trees:
    why += f"; holds task trees ({', '.join(trees)}): report them with --results {d}"
  return why


def survey(root: str | Path) -> tuple[list[str], list[str]]:
  """(the task trees under ``root`` in the paper's column order, one line per other folder
  saying why it was skipped). Hidden folders (. or _) are passed over silently."""
  root = Path(root)
  if not root.is_dir():
    raise FileNotFoundError(f"{root}: no such results directory")
  tasks, skipped = [], []
  for d in sorted(root.iterdir()):
    if not d.is_dir() or d.name.startswith((".", "_")):
      continue
    if is_task_tree(d):
      tasks.append(d.name)
    else:
      skipped.append(f"skipped {d}: {why_not_a_task(d)}")
  return sorted(tasks, key=task_order), skipped


def load_results(root: str | Path, tasks: list[str] | None = None) -> dict[str, TaskResults]:
  """The task trees under ``root`` (``survey``'s, unless the caller has them as ``tasks``)
  in the paper's column order; other folders (results/control_theory, a folder of probes or of
  run directories) are skipped."""
  if tasks is None:
    tasks, _ = survey(root)
  if not tasks:
    raise ValueError(f"{root}: no task directories (<task>/reference.json) found")
  return {t: load_task(Path(root) / t) for t in tasks}
