"""Statistics of committed runs as the text a document's table shows: per group of runs
(``GROUP_STATS``: the seeds' final scores, or their curves over training) and per source
(``SOURCE_STATS``: facts about the program, its chunks and clocks). ``doc_tables`` lays them
out. A stat's argument follows a colon: ``stays:0.9``, ``min_mean:2.05M``.
"""

from __future__ import annotations

import re
from typing import Callable

import numpy as np

from paper.run_files import Group, Source, SummaryError
from paper.stats import last_part


# ---------------------------------------------------------------------------------------
# Numbers as text


def num(x: float, digits: int) -> str:
  return "-" if x is None or not np.isfinite(x) else f"{x:.{digits}f}"


def steps_text(n) -> str:
  """Env steps in millions to three significant figures: 10240000 -> "10.2M"."""
  return "-" if n is None else f"{float(n) / 1e6:.3g}M"


def parse_steps(text: str) -> int:
  try:
    return round(float(text[:-1]) * 1e6) if text.endswith("M") else int(text)
  except ValueError:
    raise SummaryError(f"not an env-step count: {text!r} (e.g. 2048000 or 2.05M)") from None


def parse_seeds(text: str) -> set[int]:
  try:
    if re.fullmatch(r"\d+-\d+", text):
      a, b = (int(x) for x in text.split("-"))
      return set(range(a, b + 1))
    return {int(x) for x in text.split(",")}
  except ValueError:
    raise SummaryError(f"seeds={text!r}: give a range (1-4) or a list (0,2)") from None


# ---------------------------------------------------------------------------------------
# Statistics of a group's runs, each as text


def _curves(g: Group) -> np.ndarray:
  if g.curves.shape[1] == 0:
    raise SummaryError(f"group {g.key}: its source has no evaluations over training")
  return g.curves


def _from(g: Group, arg: str | None) -> np.ndarray:
  """The evaluations at or after ``arg``: env steps (2.05M), or a share of the run (50%:
  from half its last evaluation's steps); all of them without one."""
  if arg and arg.endswith("%"):
    try:
      start = float(arg[:-1]) / 100 * g.steps.max()
    except ValueError:
      raise SummaryError(f"not a share of the run: {arg!r} (e.g. 50%)") from None
  else:
    start = parse_steps(arg) if arg else 0
  keep = g.steps >= start
  if not keep.any():
    raise SummaryError(f"group {g.key}: no evaluation from {arg} env steps on")
  return keep


def _threshold(arg: str | None, stat: str) -> float:
  try:
    return float(arg)
  except (TypeError, ValueError):
    raise SummaryError(f"{stat} needs a score, e.g. {stat}:0.9") from None


def _stays(g: Group, arg, d) -> str:
  """The evaluation from which the seed mean is >= the threshold at every later one."""
  means = _curves(g).mean(0) >= _threshold(arg, "stays")
  if not means[-1]:
    return "never"
  below = np.flatnonzero(~means)
  return steps_text(g.steps[below[-1] + 1 if below.size else 0])


def _extreme_mean(g: Group, arg, d, pick) -> str:
  """The seed mean's ``pick`` (np.argmin or np.argmax) over the evaluations ``arg`` keeps."""
  keep = _from(g, arg)
  means = _curves(g).mean(0)[keep]
  i = int(pick(means))
  return f"{num(means[i], d)} at {steps_text(g.steps[keep][i])}"


def _min_mean(g: Group, arg, d) -> str:
  return _extreme_mean(g, arg, d, np.argmin)


def _min_run(g: Group, arg, d) -> str:
  keep = _from(g, arg)
  scores = _curves(g)[:, keep]
  s, t = np.unravel_index(int(np.argmin(scores)), scores.shape)
  return f"{num(scores[s, t], d)} (seed {g.seeds[s]}, {steps_text(g.steps[keep][t])})"


def _peak(g: Group, arg, d) -> str:
  return _extreme_mean(g, arg, d, np.argmax)


def _means(g: Group, arg, d) -> str:
  means = _curves(g).mean(0)[_from(g, arg)]
  return f"{num(means.min(), d)} to {num(means.max(), d)}"


def _reach(g: Group, arg, d) -> str:
  """Each seed's first evaluation above the threshold ("-" where none is)."""
  above = _curves(g) > _threshold(arg, "reach")
  return " ".join(steps_text(g.steps[row.argmax()]) if row.any() else "-" for row in above)


def _low_after(g: Group, arg, d) -> str:
  """Over the seeds, the lowest score of each after its first evaluation above the
  threshold, "lo to hi" ("-" for a seed that never passed it: then "n never")."""
  threshold = _threshold(arg, "low_after")
  lows = [row[np.argmax(row > threshold):].min() for row in _curves(g) if (row > threshold).any()]
  never = len(g.seeds) - len(lows)
  text = f"{num(min(lows), d)} to {num(max(lows), d)}" if lows else "-"
  return text + (f", {never} never" if never else "")


def _bests(g: Group, arg, d) -> str:
  best = _curves(g).max(1)
  return f"{num(best.min(), d)} to {num(best.max(), d)}"


def _avg_until(g: Group, arg, d) -> str:
  """The seed-mean curve averaged over the evaluations up to ``arg`` env steps."""
  keep = g.steps <= (parse_steps(arg) if arg else g.steps.max())
  return num(_curves(g).mean(0)[keep].mean(), d)


def _above(g: Group, arg, d) -> str:
  scores = _curves(g)
  return f"{int((scores > _threshold(arg, 'above')).sum())} of {scores.size}"


def _last20(g: Group, arg, d) -> str:
  return num(_curves(g)[:, last_part(g.steps)].mean(), d)


def _osc(g: Group, arg, d) -> str:
  per_seed = _curves(g)[:, last_part(g.steps)].std(1)
  return f"{num(per_seed.mean(), d)} ± {num(per_seed.std(), d)}"


def _seeds(g: Group, d: int) -> str:
  return " ".join(num(x, d) for x in g.final)


GROUP_STATS: dict[str, Callable[[Group, str | None, int], str]] = {
    "mean": lambda g, a, d: num(g.final.mean(), d),
    "mean_low": lambda g, a, d: f"{num(g.final.mean(), d)} ({num(g.final.min(), d)})",
    "mean_range": lambda g, a, d: (f"{num(g.final.mean(), d)} ({num(g.final.min(), d)} to "
                                   f"{num(g.final.max(), d)})"),
    "mean_std": lambda g, a, d: f"{num(g.final.mean(), d)} ± {num(g.final.std(), d)}",
    "seeds": lambda g, a, d: _seeds(g, d),
    "mean_seeds": lambda g, a, d: f"{num(g.final.mean(), d)} ({_seeds(g, d)})",
    "stays": _stays, "min_mean": _min_mean, "min_run": _min_run, "peak": _peak,
    "means": _means, "reach": _reach, "bests": _bests, "low_after": _low_after, "avg_until": _avg_until,
    "above": _above, "last20": _last20, "osc": _osc,
}
GROUP_HEADINGS = {
    "mean": "mean",
    "mean_low": "mean (lowest seed)", "mean_range": "mean (lowest to highest seed)",
    "mean_std": "mean ± std over seeds", "seeds": "per seed", "mean_seeds": "mean (per seed)",
    "stays": "seed mean >= {arg} from", "min_mean": "lowest seed mean from {arg}",
    "min_run": "lowest run from {arg}", "peak": "highest seed mean from {arg}",
    "means": "seed means from {arg}", "reach": "per seed, first above {arg}",
    "bests": "each seed's best", "low_after": "each seed's lowest after passing {arg}", "avg_until": "seed mean averaged to {arg}",
    "above": "evaluations above {arg}", "last20": "mean over the last 20%",
    "osc": "oscillation (std, last 20%)",
}


# ---------------------------------------------------------------------------------------
# Facts about a source's program, each as text


def _fact(s: Source, name: str):
  value = s.facts.get(name)
  if value is None or isinstance(value, dict):
    raise SummaryError(f"{s.path}: has no {name} (a run.py run directory has; a results "
                       "tree, for one program's methods)")
  return value


def _chunk_seconds(s: Source, arg, d) -> str:
  gaps = np.diff(_fact(s, "clock"))
  return "-" if gaps.size == 0 else f"{gaps.min():.1f} to {gaps.max():.1f}"


def _precision(s: Source) -> str:
  """The recipe's matmul precision, else one JAX_DEFAULT_MATMUL_PRECISION set (which the
  device string names), else JAX's default."""
  if s.facts.get("matmul_precision"):
    return s.facts["matmul_precision"]
  m = re.search(r"matmul precision (\w+)", s.facts.get("device") or "")
  return m[1] if m else "default"


def _device(s: Source) -> str:
  """The card's or CPU's short name: "1x NVIDIA H100 80GB HBM3 (gpu)" -> "H100"."""
  text = re.sub(r"^\d+x |NVIDIA ", "", str(_fact(s, "device")))
  return text.split(" (")[0].split()[0] if text.strip() else "-"


def _wall(s: Source) -> str:
  job = s.facts.get("job")
  if job is None:
    raise SummaryError(f"{s.path}: wall needs the source's job=FILE:WHAT")
  return str(job)


SOURCE_STATS: dict[str, Callable[[Source, str | None, int], str]] = {
    "chunks": lambda s, a, d: (f"{_fact(s, 'chunks_done')} of {_fact(s, 'chunks')} "
                               f"({steps_text(_fact(s, 'steps_per_run'))})"),
    "steps": lambda s, a, d: steps_text(_fact(s, "steps_per_run")),
    "wall": lambda s, a, d: _wall(s),
    "loop_s": lambda s, a, d: f"{_fact(s, 'loop_s'):.0f}",
    "first_chunk_s": lambda s, a, d: f"{_fact(s, 'clock')[0]:.1f}",
    "chunk_s": _chunk_seconds,
    "precision": lambda s, a, d: _precision(s),
    "commit": lambda s, a, d: str(_fact(s, "commit"))[:7],
    "device": lambda s, a, d: _device(s),
    "train_s": lambda s, a, d: f"{_fact(s, 'train_s'):.0f}",
    "run_s": lambda s, a, d: f"{_fact(s, 'run_s'):.0f}",
}
SOURCE_HEADINGS = {
    "chunks": "chunks (steps per run)", "steps": "steps per run", "wall": "process wall s",
    "loop_s": "loop s", "first_chunk_s": "first chunk s", "chunk_s": "later chunks s",
    "precision": "matmul precision", "commit": "commit", "device": "device",
    "train_s": "program wall s",
    "run_s": "run wall s",
}


def _split(stat: str) -> tuple[str, str | None]:
  name, _, arg = stat.partition(":")
  return name, arg or None


def heading(stat: str) -> str:
  name, arg = _split(stat)
  text = GROUP_HEADINGS.get(name) or SOURCE_HEADINGS.get(name)
  if text is None:
    raise SummaryError(f"unknown stat {name!r}; group stats: {', '.join(GROUP_STATS)}; "
                       f"source stats: {', '.join(SOURCE_STATS)}")
  if arg and arg.endswith("%"):
    arg = f"{arg} of the run"
  return text.replace("{arg}", arg or "the start")


def group_stat(stat: str, g: Group, digits: int) -> str:
  name, arg = _split(stat)
  if name not in GROUP_STATS:
    raise SummaryError(f"unknown group stat {name!r}; one of {', '.join(GROUP_STATS)}")
  return GROUP_STATS[name](g, arg, digits)


def source_stat(stat: str, s: Source, digits: int) -> str:
  name, arg = _split(stat)
  if name not in SOURCE_STATS:
    raise SummaryError(f"unknown source stat {name!r}; one of {', '.join(SOURCE_STATS)}")
  return SOURCE_STATS[name](s, arg, digits)
