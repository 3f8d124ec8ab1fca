"""table1.md's provenance: which code, data and recipe each task's rows ran (the rows a
task's hashes refused, ``results_tree.accept``), the jobs that made them, and their device
time."""

from __future__ import annotations

from paper.results_tree import (HASH_KEYS, TASK_NAMES, MethodResult, TaskResults,
                                recipe_group)

NOT_RECORDED = "not recorded"  # every row of the task is from before the hashes
GROUP_NAMES = {"scratch": "from scratch", "warm": "warm-started"}  # recipe_group's


def _md_table(header: list[str], rows: list[list[str]]) -> str:
  lines = [header, ["---"] * len(header), *rows]
  return "\n".join("| " + " | ".join(r) + " |" for r in lines)


def row_commit(tr: TaskResults, m: MethodResult) -> str | None:
  """The commit a row ran: its eval.json's, else its program's run.json entry's, else the
  tree's."""
  entry = ((tr.run or {}).get("programs") or {}).get(m.program) or {}
  return m.commit or entry.get("commit") or (tr.run or {}).get("commit")


def _short_commits(value: str | None) -> list[str]:
  """"a1b2...; c3d4...-dirty" -> ["a1b2c3d", "c3d4e5f-dirty"] (7 hex digits, as git)."""
  out = []
  for c in (value or "?").split("; "):
    head, dirty = (c[:-6], "-dirty") if c.endswith("-dirty") else (c, "")
    out.append(head[:7] + dirty)
  return out


def _hash_text(h: str | None, key: str, rows: list[MethodResult]) -> str:
  if h is not None:
    return f"`{h[:12]}`"
  notes = [(m.hash_notes or {}).get(key) for m in rows]
  return "null: " + next((n for n in notes if n), "no reason recorded")


def _hash_cell(tr: TaskResults, key: str) -> str:
  """The hash a task's rows share; the recipe's per ``recipe_group`` where the warm-started
  rows, held to their own recipe, are among them."""
  if tr.hashes is None:
    return NOT_RECORDED
  groups = tr.recipe_hashes or {}
  if key != "recipe_hash" or len(groups) < 2:
    return _hash_text(tr.hashes[key], key, list(tr.methods.values()))
  return "; ".join(
      _hash_text(h, key, [m for m in tr.methods.values() if recipe_group(m) == g])
      + f" ({GROUP_NAMES[g]})" for g, h in groups.items())


def provenance_markdown(results: dict[str, TaskResults]) -> str:
  """Per task, the rows kept, the commits they ran and the hashes they share; then one line
  per row refused."""
  rows, refused = [], []
  for task, tr in results.items():
    total = len(tr.methods) + len(tr.refused)
    commits = sorted({c for m in tr.methods.values() for c in _short_commits(row_commit(tr, m))})
    rows.append([TASK_NAMES.get(task, task), f"{len(tr.methods)} of {total}",
                 ", ".join(commits), *(_hash_cell(tr, k) for k in HASH_KEYS)])
    refused += [f"- {line}" for line in tr.refused]
  table = _md_table(["Task", "Rows kept", "Commits", "Code", "Data", "Recipe"], rows)
  return "\n".join([table, *([""] + refused if refused else [])])


def jobs(tr: TaskResults) -> list[dict]:
  """The device commands that made a task's tree: run.json's ``sources`` (a merged tree) or
  the run itself, each with ``device_s``: its own, else the sum of its programs'
  ``run_wall_s`` (trees merged before sources kept it)."""
  run = tr.run or {}
  programs = run.get("programs") or {}
  listed = run.get("sources") or [dict(run, programs=list(programs))]
  out = []
  for s in listed:
    seconds = s.get("device_s")
    if seconds is None:
      seconds = sum((programs.get(p) or {}).get("run_wall_s") or 0.0 for p in s["programs"])
    out.append(dict(s, device_s=float(seconds)))
  return out


def _kind(device: str | None) -> str:
  return "GPUs" if "(gpu)" in (device or "") else "CPUs" if "(cpu)" in (device or "") else (
      "unknown devices")


def runs_lines(results: dict[str, TaskResults]) -> list[str]:
  """One line per job of each task (device, date, commit, device seconds), then the device
  time summed over the jobs, per kind of device."""
  lines, totals, shared = [], {}, {}
  incomplete = " (incomplete: stopped before all its programs ran)"
  for t, tr in results.items():
    if not tr.run:
      continue
    merged = bool(tr.run.get("sources"))
    for s in jobs(tr):
      kind, job = _kind(s.get("device")), s.get("job")
      if job:  # processes side by side on one card: the job counts once, its longest
        seconds = s.get("wall_s") if s.get("wall_s") is not None else s["device_s"]
        shared[(kind, job)] = max(shared.get((kind, job), 0.0), float(seconds))
      else:
        totals.setdefault(kind, []).append(s["device_s"])
      what = f"{t} ({', '.join(s.get('programs', []))})" if merged else t
      when = (f"{s.get('date', '?')}" if merged else f"wall {tr.run.get('wall_s', '?')} s")
      stopped = s.get("complete") is False or (not merged and not s.get("complete", True))
      lines.append(f"- {what}: device {s.get('device', '?')}, {when}, commit "
                   f"{s.get('commit', '?')}, {s['device_s']:,.0f} device s"
                   + (f", side by side in job {job}" if job else "")
                   + (incomplete if stopped else ""))
    if (merged and not tr.run.get("complete", True)
        and not any(s.get("complete") is False for s in tr.run["sources"])):
      # merged before sources kept their own flag: which run stopped is not recorded
      lines.append(f"- {t}: one of these runs stopped before all its programs ran")
  for (kind, _), seconds in shared.items():
    totals.setdefault(kind, []).append(seconds)
  if totals:
    lines += ["", "Device time: " + ", ".join(
        f"{sum(v):,.0f} s on {kind} ({len(v)} job{'s' * (len(v) != 1)})"
        for kind, v in sorted(totals.items()))
        + " (each job's device_s: its runner.run calls, compilation, training and "
        "evaluations included; processes side by side in one job count once, at the "
        "longest one's wall_s)."]
  return lines
