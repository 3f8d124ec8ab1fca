"""Table 1 and Figure 1 of the paper from a results tree: ``render_report`` writes
table1.md (returns, normalised scores with IQM and CI, learning speed, oscillation, the
paper's claims answered with CIs, the runs' provenance), ``plot_figure1`` figure1.png.

The tree and its loaders are ``paper.results_tree``, the statistics ``paper.stats``, the
figure ``paper.figure``; their public names are importable from here too.
"""

from __future__ import annotations

import numpy as np

from paper.figure import FIGURE_METHODS, plot_figure1
from paper.provenance_table import provenance_markdown, runs_lines
from paper.results_tree import (BEST_WARM, BEST_WARM_LABEL, CURVE_COLUMNS, CUT_MARK,
                                FIGURE_NAME, METHODS, TABLE_NAME, TASK_NAMES, TASK_ORDER,
                                WARM_METHODS, Curves, MethodResult, best_warm,
                                Reference, TaskResults, load_curves, load_method,
                                load_reference, load_results, load_task, method_order,
                                normalize, survey, task_order)
from paper.results_tree import mark as _mark
from paper.stats import (BOOTSTRAP_REPS, BOOTSTRAP_SEED, CI_SIZE, LAST_FRACTION, THRESHOLD,
                         Crossing, MeanCurve, bootstrap_ci, difference_ci,
                         first_sustained_crossing, iqm, last_part, mean_curve, oscillation,
                         point_iqm, seed_oscillations, seed_oscillations_after_reaching,
                         seed_reaching)


# table1.md's first line, by which experiments/report.py knows a table1.md it may replace
TITLE = "# Table 1: returns (mean ± std)"


def _fmt(x: float, decimals: int) -> str:
  return f"{round(x, decimals) + 0.0:.{decimals}f}"  # + 0.0 turns -0.0 into 0.0


def _md_table(header: list[str], rows: list[list[str]]) -> str:
  lines = [header, ["---"] * len(header), *rows]
  return "\n".join("| " + " | ".join(r) + " |" for r in lines)


def _rows(results: dict[str, TaskResults]) -> dict[str, str]:
  """Method directory name -> label, in table order, over all tasks."""
  found = {}
  for tr in results.values():
    for m in tr.methods.values():
      found.setdefault(m.name, m)
  return {m.name: m.label for m in sorted(found.values(), key=method_order)}


def table1_markdown(results: dict[str, TaskResults]) -> str:
  """The paper's Table 1: raw returns, mean ± std, rows Random, Expert, then the methods."""
  header = ["Method", *(TASK_NAMES.get(t, t) for t in results)]
  refs = [tr.reference for tr in results.values()]
  rows = [["Random", *(f"{_fmt(r.random_mean, 0)} ± {_fmt(r.random_std, 0)}" for r in refs)],
          ["Expert", *(f"{_fmt(r.expert_mean, 0)} ± {_fmt(r.expert_std, 0)}" for r in refs)]]
  for name, label in _rows(results).items():
    cells = []
    for tr in results.values():
      m = tr.methods.get(name)
      cells.append("—" if m is None else
                   f"{_fmt(m.returns.mean(), 0)} ± {_fmt(m.returns.std(), 0)}{_mark(m)}")
    rows.append([label, *cells])
  return _md_table(header, rows)


def cut_lines(results: dict[str, TaskResults]) -> list[str]:
  """One line per task with runs stopped before their last chunk: which, and where."""
  lines = []
  for task, tr in results.items():
    cut = [m for m in tr.methods.values() if m.cut and m.curves is not None]
    if cut:
      parts = [f"{m.label} after {m.cut[0]} of {m.cut[1]} chunks "
               f"({int(m.curves.env_steps.max()):,} "
               f"{'gradient' if m.method == 'bc' else 'env'} steps)" for m in cut]
      lines.append(f"- {TASK_NAMES.get(task, task)}: " + "; ".join(parts))
  return lines


def normalized_markdown(results: dict[str, TaskResults]) -> str:
  """Cells "mean / IQM [CI]" of the per-seed normalised scores; with several tasks, a last
  column pools the tasks a method has all of (IQM and CI stratified by task)."""
  pooled = len(results) > 1
  header = ["Method", *(TASK_NAMES.get(t, t) for t in results)] + (["All tasks"] * pooled)
  rows = []
  for name, label in _rows(results).items():
    cells, strata, any_cut = [], [], False
    for tr in results.values():
      m = tr.methods.get(name)
      if m is None:
        cells.append("—")
        continue
      any_cut = any_cut or bool(m.cut)
      s = normalize(tr.reference, m.returns)
      strata.append(s)
      lo, hi = bootstrap_ci([s])
      cells.append(f"{_fmt(s.mean(), 2)} / {_fmt(point_iqm(s), 2)} [{_fmt(lo, 2)}, "
                   f"{_fmt(hi, 2)}]{_mark(m)}")
    if pooled:
      if len(strata) < len(results):
        cells.append("—")
      else:
        flat = np.concatenate(strata)
        lo, hi = bootstrap_ci(strata)
        cells.append(f"{_fmt(flat.mean(), 2)} / {_fmt(point_iqm(flat), 2)} "
                     f"[{_fmt(lo, 2)}, {_fmt(hi, 2)}]{CUT_MARK if any_cut else ''}")
    rows.append([label, *cells])
  return _md_table(header, rows)


def learning_speed(tr: TaskResults, name: str, threshold: float = THRESHOLD) -> Crossing | None:
  """When method ``name``'s seed-mean normalised curve on this task stays above
  ``threshold``; None where it has no curves."""
  m = tr.methods.get(name)
  if m is None or m.curves is None:
    return None
  c = mean_curve(m.curves, tr.reference, f"{tr.task}/{name}/curves.csv")
  return first_sustained_crossing(c.env_steps, c.wall_s, c.mean, threshold)


def learning_speed_markdown(results: dict[str, TaskResults], threshold: float = THRESHOLD) -> str:
  header = ["Method", *(TASK_NAMES.get(t, t) for t in results)]
  rows = []
  for name, label in _rows(results).items():
    cells = []
    for tr in results.values():
      c = learning_speed(tr, name, threshold)
      # BC takes no environment steps: its curves count gradient steps.
      unit = " gradient steps" if c is not None and tr.methods[name].method == "bc" else ""
      cells.append("—" if c is None else ("never" if c.env_steps is None else
                   f"{c.env_steps:,}{unit} ({_fmt(c.wall_s, 0)} s)") + _mark(tr.methods[name]))
    rows.append([label, *cells])
  return _md_table(header, rows)


def oscillation_markdown(results: dict[str, TaskResults]) -> str:
  """Cells "mean ± std over seeds" of each seed's ``oscillation``."""
  header = ["Method", *(TASK_NAMES.get(t, t) for t in results)]
  rows = []
  for name, label in _rows(results).items():
    cells = []
    for tr in results.values():
      m = tr.methods.get(name)
      if m is None or m.curves is None:
        cells.append("—")
        continue
      o = seed_oscillations(m.curves, tr.reference)
      cells.append(f"{_fmt(o.mean(), 3)} ± {_fmt(o.std(), 3)}{_mark(m)}")
    rows.append([label, *cells])
  return _md_table(header, rows)


CLAIMS = (
    "C-GAIL ends at the expert, ahead of GAIL, BC, AIRL and DAgger (Table 1).",
    "C-GAIL reaches the expert sooner than GAIL (Figure 1).",
    "C-GAIL oscillates less around the expert than GAIL (Figure 1).")
BASELINES = ("gail", "bc", "airl", "dagger")  # from scratch: never the WARM_METHODS rows
WARM_NOTE = ("The rows warm-started from BC are left out: the claims are the paper's, of C-GAIL "
             "and GAIL from a fresh policy.")


def _difference(a: np.ndarray, b: np.ndarray, spec: str) -> tuple[str, int]:
  """"diff [lo, hi]" of mean(a) - mean(b) in format ``spec`` (NaNs dropped), and its sign:
  1 where the whole CI is above 0, -1 below, 0 where it holds 0 or a side has no values."""
  a, b = a[np.isfinite(a)], b[np.isfinite(b)]
  if not len(a) or not len(b):
    return "—", 0
  lo, hi = difference_ci(a, b)
  text = f"{a.mean() - b.mean():{spec}} [{lo:{spec}}, {hi:{spec}}]"
  return text, (1 if lo > 0 else -1 if hi < 0 else 0)


def _tally(signs: list[int], holds: int) -> str:
  """How many cells' CIs hold the claim (sign ``holds``), go against it, or say neither."""
  n = len(signs)
  return (f"{signs.count(holds)} of {n} comparisons hold it (the 95% CI excludes 0 on the "
          f"claim's side), {signs.count(-holds)} go against it, {signs.count(0)} show "
          "neither.")


def claims_markdown(results: dict[str, TaskResults], threshold: float = THRESHOLD) -> str:
  """The paper's three claims, each answered per task and per C-GAIL k against the other
  methods: differences of seed means with 95% bootstrap CIs (each side's seeds resampled)."""
  header = ["Comparison", *(TASK_NAMES.get(t, t) for t in results)]
  found = {m.name: m for tr in results.values() for m in tr.methods.values()}
  cgail = sorted((m.k, n, m.label) for n, m in found.items() if m.method == "cgail")
  others = [(n, m.label) for method in BASELINES for n, m in found.items()
            if m.method == method]
  # a seed that never stays above the threshold counts at its last evaluation
  budget = lambda x, c: np.where(np.isnan(x), float(c.env_steps.max()), x)
  final_rows, reach_rows, osc_rows, signs = [], [], [], ([], [], [])
  for _, name, label in cgail:
    for other_name, other_label in others:
      cells = []
      for tr in results.values():
        m, o = tr.methods.get(name), tr.methods.get(other_name)
        if m is None or o is None:
          cells.append("—")
          continue
        text, sign = _difference(normalize(tr.reference, m.returns),
                                 normalize(tr.reference, o.returns), "+.2f")
        cells.append(text + (CUT_MARK if m.cut or o.cut else ""))
        if text != "—":
          signs[0].append(sign)
      final_rows.append([f"{label} − {other_label}", *cells])
    reach, osc = [], []
    for tr in results.values():
      m, g = tr.methods.get(name), tr.methods.get("gail")
      if m is None or g is None or m.curves is None or g.curves is None:
        reach.append("—")
        osc.append("—")
        continue
      rm, rg = seed_reaching(m.curves, tr.reference, threshold), seed_reaching(
          g.curves, tr.reference, threshold)
      counts = (f"({int(np.isfinite(rm).sum())}/{len(rm)} vs "
                f"{int(np.isfinite(rg).sum())}/{len(rg)})")
      if not np.isfinite(rm).any() and not np.isfinite(rg).any():
        reach.append(f"neither {counts}")
      else:
        text, sign = _difference(budget(rm, m.curves), budget(rg, g.curves), "+,.0f")
        reach.append(f"{text} {counts}")
        signs[1].append(sign)
      om = seed_oscillations_after_reaching(m.curves, tr.reference, threshold)
      og = seed_oscillations_after_reaching(g.curves, tr.reference, threshold)
      text, sign = _difference(om, og, "+.3f")
      osc.append(f"{text} ({int(np.isfinite(om).sum())}/{len(om)} vs "
                 f"{int(np.isfinite(og).sum())}/{len(og)})")
      if text != "—":
        signs[2].append(sign)
    reach_rows.append([f"{label} − GAIL", *reach])
    osc_rows.append([f"{label} − GAIL", *osc])
  if not cgail:
    return "No C-GAIL runs: the claims cannot be answered."
  return "\n".join([
      f"1. {CLAIMS[0]} Final normalised score, C-GAIL minus the other method "
      "(positive: C-GAIL ahead).", "", _md_table(header, final_rows), "",
      _tally(signs[0], 1), "",
      f"2. {CLAIMS[1]} Env steps from which each seed's own curve stays above "
      f"{threshold:g}, C-GAIL minus GAIL (negative: sooner); a seed that never does counts at "
      "its last evaluation, which flatters it; in brackets after the CI, the seeds that "
      "did, C-GAIL's vs GAIL's (neither: no seed of either did, so no comparison).", "",
      _md_table(header, reach_rows), "",
      _tally(signs[1], -1), "",
      f"3. {CLAIMS[2]} Each seed's std of its normalised curve from its first evaluation "
      f"above {threshold:g} to its last, C-GAIL minus GAIL (negative: less oscillation); "
      "seeds that never pass it are left out (after the CI: the seeds counted).", "",
      _md_table(header, osc_rows), "", _tally(signs[2], -1)])


def _has_warm(results: dict[str, TaskResults]) -> bool:
  return any(m.method in WARM_METHODS for tr in results.values() for m in tr.methods.values())


def best_warm_line(shown: dict[str, TaskResults]) -> list[str]:
  """The k each task's warm-started C-GAIL row took (none where no task has the row)."""
  picks = [f"{TASK_NAMES.get(t, t)} k={tr.methods[BEST_WARM].k:g}"
           for t, tr in shown.items() if BEST_WARM in tr.methods]
  if not picks:
    return []
  return [f"{BEST_WARM_LABEL}: per task, the k of the warm-started program whose seeds' mean "
          f"final return is highest, chosen on these runs: {', '.join(picks)}.", ""]


def render_report(results: dict[str, TaskResults], threshold: float = THRESHOLD) -> str:
  """The whole table1.md. The tables show one warm-started C-GAIL row, each task's best k
  (``best_warm``); the claims and the provenance read every row."""
  seed_counts = sorted({len(m.seeds) for tr in results.values() for m in tr.methods.values()})
  seeds = "/".join(map(str, seed_counts)) or "0"
  shown = {t: best_warm(tr) for t, tr in results.items()}
  cuts = cut_lines(shown)
  parts = [
      TITLE, "",
      table1_markdown(shown), "",
      *best_warm_line(shown),
      "Random and Expert: mean ± std over evaluation episodes (reference.json, from the demo "
      f"sidecar). Methods: mean ± std (ddof=0) over the {seeds} seeds' final mean evaluation "
      "returns. —: not run." + (f" {CUT_MARK.strip()}: stopped by its time limit before "
                                "its last chunk, so at fewer steps than asked:"
                                if cuts else ""), *cuts, "",
      "# Normalised score: mean / IQM [95% CI of the IQM]", "",
      normalized_markdown(shown), "",
      "Per seed (return - random mean) / (expert mean - random mean). IQM: 25% trimmed mean "
      "(rliable; with 5 seeds the mean of the middle 3). CI: percentile bootstrap over seeds, "
      f"stratified by task, {BOOTSTRAP_REPS} draws, seed {BOOTSTRAP_SEED}.", "",
      f"# Learning speed: env steps (wall s) from which the normalised return stays > "
      f"{threshold:g}", "",
      learning_speed_markdown(shown, threshold), "",
      "Seed-mean normalised curve (curves.csv) at the env steps all seeds evaluated at; the "
      "first evaluation after which it stays above the threshold to the last one. wall s: "
      "seed mean. BC's are counted in gradient steps (it takes no environment steps). never: "
      "it does not; —: no curves; †: as above.", "",
      f"# Oscillation: std of the normalised score over the last {LAST_FRACTION:.0%} of "
      "training", "",
      oscillation_markdown(shown), "",
      "Per seed, the population std of its normalised curve over the evaluations at env steps "
      f">= {1 - LAST_FRACTION:g} x its last one; mean ± std over seeds. With few evaluations "
      "per run it rests on few points (at 10 chunks, the last 2 or 3; a run cut after one "
      "chunk (†) has one, so 0).", "",
      "# The paper's claims", "",
      *([WARM_NOTE, ""] if _has_warm(results) else []),
      claims_markdown(results, threshold), "",
      f"CIs: 95% percentile bootstrap of the difference of seed means, each side's seeds "
      f"resampled, {BOOTSTRAP_REPS} draws, seed {BOOTSTRAP_SEED}. †: as above.",
  ]
  parts += ["", "# Provenance: the code, data and recipe each task's rows ran", "",
            provenance_markdown(results), "",
            "Code: git's tree id of cgail_jax/ as the run found it on disk; Data: sha1 of the "
            "git blob ids of the task's own files in the data/ the run found (its demos, their "
            "sidecar, its expert; another task's files do not count); Recipe: sha256 of the "
            "task's resolved recipes, demos, evaluation and seeds. "
            "A task's rows are kept together only where all three agree"
            + (" (the rows warm-started from BC ran their own recipe: theirs must agree among "
               "them)" if _has_warm(results) else "")
            + "; not recorded: every row of the task is from before the runs recorded them, so "
            "nothing was checked."]
  runs = runs_lines(results)
  if runs:
    parts += ["", "# Runs", "", *runs]
  return "\n".join(parts) + "\n"


__all__ = [  # with the names re-exported from results_tree, stats and figure
    "BOOTSTRAP_REPS", "BOOTSTRAP_SEED", "CI_SIZE", "CURVE_COLUMNS", "CUT_MARK", "Crossing",
    "Curves", "FIGURE_METHODS", "FIGURE_NAME", "LAST_FRACTION", "METHODS", "MeanCurve",
    "MethodResult", "Reference", "TABLE_NAME", "TASK_NAMES", "TASK_ORDER", "THRESHOLD", "TITLE",
    "TaskResults", "WARM_METHODS", "WARM_NOTE", "BEST_WARM", "BEST_WARM_LABEL", "best_warm",
    "best_warm_line", "bootstrap_ci", "claims_markdown",
    "cut_lines", "difference_ci",
    "first_sustained_crossing", "iqm",
    "last_part", "learning_speed", "learning_speed_markdown", "load_curves", "load_method",
    "load_reference", "load_results", "load_task", "mean_curve", "method_order",
    "normalize", "normalized_markdown", "oscillation", "oscillation_markdown",
    "plot_figure1", "point_iqm", "render_report", "seed_oscillations",
    "seed_oscillations_after_reaching", "seed_reaching", "survey", "table1_markdown",
    "task_order",
]
