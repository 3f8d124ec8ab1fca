"""doc_tables' ``phase`` layout: a run's evaluations by where its envs stood on their shared
episode clock. On a task that never terminates every env of a run starts at step 0 and meets
the time limit in the same iteration as the others, so between restarts no rollout holds a
step near a reset, while every evaluation starts from one."""

from __future__ import annotations

from paper.run_files import SummaryError

_PHASE_BINS = 4


def phase(sources, o, d) -> tuple[list[str], list[list[str]]]:
  """The table's heading and rows (doc_tables' options ``o``, digits ``d``)."""
  try:
    episode, stall = int(o.get("episode", "1000")), float(o.get("stall", "0.05"))
  except ValueError:
    raise SummaryError("phase: episode= a whole number of steps, stall= a score") from None
  if episode < _PHASE_BINS:
    raise SummaryError(f"phase: episode={episode}: at least {_PHASE_BINS} steps")
  pooled = [[] for _ in range(_PHASE_BINS)]
  rows = []
  for s in sources:
    num_envs = s.facts.get("num_envs")
    if not num_envs:
      raise SummaryError(f"phase: {s.path}: no num_envs in its config.json's recipe")
    if s.facts.get("staggered_starts"):
      raise SummaryError(f"phase: {s.path}: its envs started staggered, on no shared clock")
    bins = [[] for _ in range(_PHASE_BINS)]
    for g in s.groups:
      for i, steps in enumerate(g.steps):
        t = steps / num_envs  # steps per env: the envs of a run step in lockstep
        if t >= episode:
          bins[int((t % episode) * _PHASE_BINS // episode)] += list(g.curves[:, i])
    pooled = [p + b for p, b in zip(pooled, bins)]
    rows.append([s.label] + [_phase_cell(b, stall, d) for b in bins])
  if len(sources) > 1:
    rows.append(["all"] + [_phase_cell(b, stall, d) for b in pooled])
  width = episode / _PHASE_BINS
  header = [o.get("first", "run")] + [f"{i * width:g}-{(i + 1) * width:g} steps in"
                                      for i in range(_PHASE_BINS)]
  return header, rows


def _phase_cell(scores: list[float], stall: float, d: int) -> str:
  scores = [x for x in scores if x == x]  # a run stopped before that evaluation: NaN
  if not scores:
    return "—"
  low = sum(x < stall for x in scores)
  return f"{low} of {len(scores)} stalled, mean {sum(scores) / len(scores):.{d}f}"
