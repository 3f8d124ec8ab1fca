"""results/table1/ holds the grid at Table 1's settings as far as it has run: each task's
rows are kept together by the report (one code, task data and recipe hash), each finished
every chunk of its program (none cut by a time limit), and each ran on one GPU that its
run.json names."""

import json

import pytest

from cgail_jax import envs
from paper import results_tree

from conftest import ROOT

TABLE1 = ROOT / "results" / "table1" / "rebuild"
TASKS = sorted(p.parent.name for p in TABLE1.glob("*/reference.json"))


def test_the_folder_holds_paper_tasks():
  assert TASKS and set(TASKS) <= set(envs.PAPER_TASKS)


@pytest.mark.parametrize("task", TASKS)
def test_every_row_is_kept_finished_and_from_one_gpu(task):
  tr = results_tree.load_task(TABLE1 / task)
  assert tr.refused == () and tr.hashes and all(tr.hashes.values()), tr.refused
  run = json.loads((TABLE1 / task / "run.json").read_text())
  for name, m in tr.methods.items():
    row = json.loads((TABLE1 / task / name / "eval.json").read_text())
    assert row["chunks_done"] == row["chunks"], name
    device = run["programs"][m.program].get("device") or run["device"]
    assert device.startswith("1x NVIDIA") and device.endswith("(gpu)"), (name, device)
