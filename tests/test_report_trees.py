"""Which folders of a results tree the report reads, and the provenance it accepts: task
trees known by what they hold (not by a stray eval.json), rows of a task accepted together
only where their code, data and recipe hashes agree, and the device time of each job."""

import json
import shutil

from paper import report

from test_report import load_experiment, make_tree, section


def add_probe_folder(root):
  """results/cpu_probes as committed: notes, and a run.py run directory (config.json and an
  eval.json of ``runs``, no ``method``) that once made it look like a task tree."""
  run = root / "cpu_probes" / "halfcheetah_seed0_start-2026-12-21-cpu"
  run.mkdir(parents=True)
  (root / "cpu_probes" / "notes.md").write_text("# a probe\n")
  (run / "config.json").write_text(json.dumps({"args": {"env": "halfcheetah"}}))
  (run / "eval.json").write_text(json.dumps({"runs": [{"k": 0.0, "seed": 0}]}))


def test_a_probe_folder_with_an_eval_json_is_skipped_with_one_line(tmp_path, capsys):
  root = make_tree(tmp_path / "results")
  add_probe_folder(root)
  nested = root / "budget_1e7"  # a folder of task trees, reported with its own --results
  shutil.copytree(root / "hopper", nested / "hopper")
  exp = load_experiment()
  table_path, _ = exp.main(exp.Args(results=root))
  assert section(table_path.read_text(), "Table 1")["Method"] == ["Ant", "Hopper"]
  out = capsys.readouterr().out
  skipped = [line for line in out.splitlines() if line.startswith("skipped ")]
  assert skipped == [
      f"skipped {nested}: not a task tree (no reference.json, reproduce.py run.json or method "
      f"eval.json); holds task trees (hopper): report them with --results {nested}",
      f"skipped {root / 'cpu_probes'}: not a task tree (no reference.json, reproduce.py "
      "run.json or method eval.json); holds run.py run directories "
      "(halfcheetah_seed0_start-2026-12-21-cpu)",
      f"skipped {root / 'dynamics'}: not a task tree (no reference.json, reproduce.py "
      "run.json or method eval.json)"]
  assert list(report.load_results(nested)) == ["hopper"]


def test_a_task_tree_is_known_by_any_of_its_files(tmp_path):
  root = make_tree(tmp_path / "results", tasks=("hopper",))
  for name in ("ant", "swimmer", "walker2d"):
    (root / name).mkdir()
  (root / "ant" / "reference.json").write_text("{}")
  (root / "swimmer" / "run.json").write_text(json.dumps({"programs": {}}))
  (root / "walker2d" / "gail").mkdir()
  (root / "walker2d" / "gail" / "eval.json").write_text(json.dumps({"method": "gail"}))
  tasks, skipped = report.survey(root)
  assert tasks == ["ant", "hopper", "swimmer", "walker2d"]  # each then loads, or says why not
  assert [line.split(":")[0] for line in skipped] == [f"skipped {root / 'dynamics'}"]
