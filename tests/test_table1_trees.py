"""results/table1/ holds Table 1 as collected so far. Its job ledger (``jobs/``, one folder
per device command, experiments/paper/jobs.py) records every GPU job that ran Table 1's
programs; the jobs sum to at most 90 minutes. A task tree (``<task>/``) is there only when
whole: the paper's rows (BC, DAgger, AIRL, GAIL, C-GAIL at k = 0.1, 1, 10, 5 seeds each),
kept together by the report (one code, task data and recipe hash), each run to its last
chunk, on one kind of GPU, in jobs of the ledger; table1.md is report.py's output of the
task trees."""

import json

import pytest

from cgail_jax import envs, provenance
from paper import jobs, report, results_tree

from conftest import ROOT

TABLE1 = ROOT / "results" / "table1"
TASKS = sorted(p.parent.name for p in TABLE1.glob("*/reference.json"))
PAPER_ROWS = {"bc", "dagger", "airl", "gail", "cgail_k0.1", "cgail_k1", "cgail_k10"}
GPU_BUDGET_S = 90 * 60  # the paper's rows, summed over every recorded job
LEDGER = jobs.ledger(TABLE1)


def test_the_ledger_holds_gpu_jobs_that_sum_to_at_most_90_minutes():
  assert LEDGER and all(j.card.startswith("NVIDIA ") for j in LEDGER), LEDGER
  assert len({j.job_id for j in LEDGER}) == len(LEDGER)
  assert sum(j.seconds for j in LEDGER) <= GPU_BUDGET_S


def test_the_ledger_ran_one_code_and_cgail_jax_stays_it_until_every_task_is_in():
  """The rows of different jobs join one task tree only if they ran one code; a change to
  cgail_jax/ while Table 1 is collected would leave the rows already run unable to join the
  ones still to run."""
  ran = {json.loads(ev.read_text())["code_hash"]
         for j in LEDGER for tree in j.trees for ev in tree.glob("*/eval.json")}
  assert len(ran) == 1, ran
  if set(TASKS) >= set(envs.PAPER_TASKS):
    return
  now = provenance.tree_hash(ROOT / "cgail_jax")
  assert ran == {now}, (f"cgail_jax/ is {now[:7]}, the ledger's rows ran {sorted(ran)}: "
                        "keep the code Table 1 is collected at, or start its ledger again")


def test_the_task_trees_are_paper_tasks():
  assert set(TASKS) <= set(envs.PAPER_TASKS)


@pytest.mark.parametrize("task", TASKS)
def test_every_paper_row_is_kept_finished_from_one_gpu_kind_and_a_ledger_job(task):
  tr = results_tree.load_task(TABLE1 / task)
  assert tr.refused == () and tr.hashes and all(tr.hashes.values()), tr.refused
  assert PAPER_ROWS <= set(tr.methods), sorted(PAPER_ROWS - set(tr.methods))
  run = json.loads((TABLE1 / task / "run.json").read_text())
  cards = set()
  for name, m in tr.methods.items():
    row = json.loads((TABLE1 / task / name / "eval.json").read_text())
    assert row["chunks_done"] == row["chunks"] and len(row["runs"]) == 5, name
    cards.add(run["programs"][m.program].get("device") or run["device"])
  assert len(cards) == 1 and cards.pop().startswith("1x NVIDIA "), cards
  ran_in = {s.get("job") for s in run.get("sources") or [run]}
  assert ran_in <= {j.job_id for j in LEDGER}, ran_in


def test_table1_md_is_the_reports_output_of_the_task_trees():
  table = TABLE1 / report.TABLE_NAME
  if not TASKS:
    assert not table.exists()
    return
  tasks, _ = report.survey(TABLE1)
  assert table.read_text() == report.render_report(report.load_results(TABLE1, tasks))

