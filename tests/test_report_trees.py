"""Which folders of a results tree the report reads, and the provenance it accepts: task
trees known by what they hold (not by a stray eval.json), rows of a task accepted together
only where their code, data and recipe hashes agree (the rows warm-started from BC: their
recipe among themselves), and the device time of each job."""

import json
import shutil

import pytest

from paper import report

from test_report import (GAIL_CURVE, load_experiment, make_tree, section, to_return,
                         write_method)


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


CODE, DATA, RECIPE = "c0de" * 10, "da7a" * 10, "9ec1" * 16


def stamp(root, task, names, **hashes):
  """Writes the hashes a reproduce.py row records into the eval.json of rows ``names``."""
  for name in names:
    path = root / task / name / "eval.json"
    row = json.loads(path.read_text())
    row.update({"code_hash": CODE, "data_hash": DATA, "task_data_hash": DATA,
                "recipe_hash": RECIPE, "commit": "abcdef0123", "hash_notes": {}}, **hashes)
    path.write_text(json.dumps(row))


HOPPER_ROWS = ("cgail_k0.1", "cgail_k2", "cgail_k10", "gail", "bc")


def test_rows_that_share_their_hashes_are_kept_and_the_table_names_them(tmp_path):
  root = make_tree(tmp_path / "results")
  stamp(root, "hopper", HOPPER_ROWS)
  results = report.load_results(root)
  assert results["hopper"].refused == () and list(results["hopper"].methods) == [
      "cgail_k0.1", "cgail_k2", "cgail_k10", "gail", "bc"]
  assert results["hopper"].hashes == {"code_hash": CODE, "task_data_hash": DATA,
                                      "recipe_hash": RECIPE}
  prov = section(report.render_report(results), "Provenance")
  assert prov["Hopper"] == ["5 of 5", "abcdef0", f"`{CODE[:12]}`", f"`{DATA[:12]}`",
                            f"`{RECIPE[:12]}`"]
  # ant's rows recorded none: kept, and the table says so rather than show a hash
  assert prov["Ant"] == ["4 of 4", "abc", "not recorded", "not recorded", "not recorded"]


def test_a_row_whose_hash_differs_is_refused_with_one_line(tmp_path, capsys):
  root = make_tree(tmp_path / "results")
  stamp(root, "hopper", HOPPER_ROWS[:-1])
  stamp(root, "hopper", ["bc"], code_hash="0ther" * 8, recipe_hash=None,
        hash_notes={"recipe_hash": "why"})
  stamp(root, "ant", ["cgail_k2", "cgail_k10", "cgail_k0.1"])  # ant's GAIL: no hashes
  exp = load_experiment()
  text = exp.main(exp.Args(results=root))[0].read_text()
  bc_line = (f"refused hopper/bc: code_hash {('0ther' * 8)[:12]}, not cgail_k0.1's "
             f"{CODE[:12]}; recipe_hash null, not cgail_k0.1's {RECIPE[:12]} (a task's rows "
             "must share code, data and recipe)")
  gail_line = ("refused ant/gail: it recorded no hashes (made before them), so it cannot be "
               "checked against cgail_k0.1's")
  assert f"- {gail_line}\n- {bc_line}" in text  # in the table, in column order
  out = capsys.readouterr().out.splitlines()
  assert out[-3:-1] == [gail_line, bc_line]  # and printed, one line each
  table = section(text, "Table 1")
  assert "BC" not in table and table["GAIL"][0] == "—"  # refused rows count nowhere
  assert section(text, "Provenance")["Hopper"][0] == "4 of 5"
  assert "C-GAIL k=2 − BC" not in text  # no BC row left to compare with


def test_rows_are_held_to_their_tasks_own_data_not_all_of_data(tmp_path):
  """Another task's files shipped between two programs change data/'s hash, not the task's:
  the row is kept; a row that read other demos or another expert of the task is refused."""
  root = make_tree(tmp_path / "results")
  stamp(root, "hopper", HOPPER_ROWS[:-1])
  stamp(root, "hopper", ["bc"], data_hash="0da7a" * 8)
  assert list(report.load_results(root)["hopper"].methods) == list(HOPPER_ROWS)
  stamp(root, "hopper", ["bc"], task_data_hash="0da7a" * 8)
  tr = report.load_results(root)["hopper"]
  assert "bc" not in tr.methods and tr.refused == (
      f"refused hopper/bc: task_data_hash {('0da7a' * 8)[:12]}, not cgail_k0.1's "
      f"{DATA[:12]} (a task's rows must share code, data and recipe)",)


WARM = "3a6f" * 16  # the warm-started rows' recipe: another by design
WARM_ROWS = {"cgail_warm_k2": ("cgail_warm", 2.0, "C-GAIL k=2, warm-started from BC"),
             "cgail_warm_k10": ("cgail_warm", 10.0, "C-GAIL k=10, warm-started from BC"),
             "gail_warm": ("gail_warm", 0.0, "GAIL, warm-started from BC")}


def add_warm_rows(task_dir):
  for name, (method, k, label) in WARM_ROWS.items():
    write_method(task_dir, name, method, k, label, to_return(task_dir.name, [0.95] * 5),
                 GAIL_CURVE)


def test_a_tree_from_before_the_warm_rows_reports_the_same_without_them(tmp_path):
  root = make_tree(tmp_path / "results")
  before = report.render_report(report.load_results(root))
  add_warm_rows(root / "hopper")
  now = report.render_report(report.load_results(root))
  assert "warm" not in before and f"| {report.BEST_WARM_LABEL} |" in now
  assert "| C-GAIL k=2, warm-started from BC |" not in now  # one warm C-GAIL row: its best k
  for heading in ("Table 1", "Normalised", "Learning speed", "Oscillation"):
    assert section(before, heading) == {
        k: v for k, v in section(now, heading).items() if "warm" not in k}, heading
  # the claims are the paper's: the rows warm-started from BC change nothing there
  claims = lambda text: text.split("# The paper's claims")[1].split("\n# ")[0]
  assert report.WARM_NOTE in now and report.WARM_NOTE not in before
  assert claims(now).replace(report.WARM_NOTE + "\n\n", "") == claims(before)


def test_warm_rows_are_held_to_their_own_recipe_and_to_the_tasks_code_and_data(tmp_path, capsys):
  root = make_tree(tmp_path / "results", tasks=("hopper",))
  add_warm_rows(root / "hopper")
  stamp(root, "hopper", HOPPER_ROWS)
  stamp(root, "hopper", list(WARM_ROWS), recipe_hash=WARM)
  results = report.load_results(root)["hopper"]
  assert results.refused == () and list(results.methods)[-3:] == [
      "cgail_warm_k2", "cgail_warm_k10", "gail_warm"]  # the paper's rows first
  assert results.methods["cgail_warm_k10"].k == 10.0
  assert results.recipe_hashes == {"scratch": RECIPE, "warm": WARM}
  prov = section(report.render_report({"hopper": results}), "Provenance")["Hopper"]
  assert prov[0] == "8 of 8" and prov[-1] == (
      f"`{RECIPE[:12]}` (from scratch); `{WARM[:12]}` (warm-started)")
  # a warm row that ran other code, or another recipe than its group's, is refused; so is
  # a from-scratch row that ran the warm recipe
  stamp(root, "hopper", ["cgail_warm_k10"], code_hash="0ther" * 8, recipe_hash=WARM)
  stamp(root, "hopper", ["gail_warm"], recipe_hash=RECIPE)
  stamp(root, "hopper", ["bc"], recipe_hash=WARM)
  exp = load_experiment()
  text = exp.main(exp.Args(results=root))[0].read_text()
  assert capsys.readouterr().out.splitlines()[-4:-1] == [
      f"refused hopper/bc: recipe_hash {WARM[:12]}, not cgail_k0.1's {RECIPE[:12]} (a task's "
      "rows must share code, data and recipe)",
      f"refused hopper/cgail_warm_k10: code_hash {('0ther' * 8)[:12]}, not cgail_k0.1's "
      f"{CODE[:12]} (a task's rows must share code, data and recipe)",
      f"refused hopper/gail_warm: recipe_hash {RECIPE[:12]}, not cgail_warm_k2's "
      f"{WARM[:12]} (a task's rows must share code, data and recipe)"]
  table = section(text, "Table 1")
  assert report.BEST_WARM_LABEL in table and "GAIL, warm-started from BC" not in table
  assert "chosen on these runs: Hopper k=2." in text  # k = 10's row was refused
  assert section(text, "Provenance")["Hopper"][0] == "5 of 8"


def test_the_warm_c_gail_row_is_each_tasks_best_k_and_the_smaller_on_a_tie(tmp_path):
  root = make_tree(tmp_path / "results", tasks=("ant", "hopper"))
  for task, scores in (("ant", {2.0: 0.80, 10.0: 0.95}), ("hopper", {2.0: 0.9, 10.0: 0.9})):
    for k, score in scores.items():
      write_method(root / task, f"cgail_warm_k{k:g}", "cgail_warm", k,
                   f"C-GAIL k={k:g}, warm-started from BC", to_return(task, [score] * 5),
                   GAIL_CURVE)
  results = report.load_results(root)
  shown = {t: report.best_warm(tr) for t, tr in results.items()}
  assert [shown[t].methods[report.BEST_WARM].k for t in ("ant", "hopper")] == [10.0, 2.0]
  best = shown["ant"].methods[report.BEST_WARM]
  assert best.returns.tolist() == results["ant"].methods["cgail_warm_k10"].returns.tolist()
  text = report.render_report(results)
  assert "chosen on these runs: Ant k=10, Hopper k=2." in text
  assert report.normalized_markdown(shown).count(report.BEST_WARM_LABEL) == 1
  # the provenance still counts every row the tree holds
  assert "cgail_warm_k2" in results["ant"].methods and len(shown["ant"].methods) == len(
      results["ant"].methods) - 1


def test_each_jobs_device_seconds_are_summed_per_kind_of_device(tmp_path):
  root = make_tree(tmp_path / "results")
  programs = {"cgail": {"run_wall_s": 100.0, "commit": "a" * 40},
              "bc": {"run_wall_s": 30.0}, "dagger": {"run_wall_s": 12.5}}
  (root / "hopper" / "run.json").write_text(json.dumps({  # a merged tree: two jobs
      "task": "hopper", "programs": programs, "sources": [
          {"device": "1x NVIDIA H200 (gpu)", "date": "d1", "commit": "a" * 40,
           "programs": ["cgail"], "device_s": 100.0},
          {"device": "1x NVIDIA H100 (gpu)", "date": "d2", "commit": "b" * 40,
           "programs": ["bc", "dagger"]}]}))  # merged before sources had device_s
  (root / "ant" / "run.json").write_text(json.dumps({
      "task": "ant", "device": "1x cpu (cpu)", "wall_s": 60.0, "device_s": 50.0,
      "commit": "c" * 40, "programs": {"cgail": {"run_wall_s": 50.0}}}))
  runs = report.render_report(report.load_results(root)).split("# Runs\n\n", 1)[1]
  assert runs.splitlines() == [
      f"- ant: device 1x cpu (cpu), wall 60.0 s, commit {'c' * 40}, 50 device s",
      f"- hopper (cgail): device 1x NVIDIA H200 (gpu), d1, commit {'a' * 40}, 100 device s",
      f"- hopper (bc, dagger): device 1x NVIDIA H100 (gpu), d2, commit {'b' * 40}, "
      "42 device s", "",
      "Device time: 50 s on CPUs (1 job), 142 s on GPUs (2 jobs) (each job's device_s: its "
      "runner.run calls, compilation, training and evaluations included; processes side by "
      "side in one job count once, at the longest one's wall_s)."]


def test_processes_side_by_side_in_one_job_count_once_at_the_longest(tmp_path):
  """reproduce_programs.sh's processes share the card and the clock: their trees, merged,
  keep the job, and the device time counts it once, at its longest process's wall_s."""
  root = make_tree(tmp_path / "results")
  gpu = "1x NVIDIA H100 (gpu)"
  programs = {p: {"run_wall_s": s} for p, s in (("cgail", 300.0), ("bc", 80.0),
                                                 ("dagger", 150.0), ("airl", 200.0))}
  (root / "hopper" / "run.json").write_text(json.dumps({
      "task": "hopper", "programs": programs, "sources": [
          {"device": gpu, "programs": ["cgail"], "device_s": 300.0, "wall_s": 310.0},
          *({"device": gpu, "programs": [p], "device_s": programs[p]["run_wall_s"],
             "wall_s": programs[p]["run_wall_s"] + 10, "job": "programs-x"}
            for p in ("bc", "dagger", "airl"))]}))
  runs = report.render_report(report.load_results(root)).split("# Runs\n\n", 1)[1]
  assert "- hopper (airl): device 1x NVIDIA H100 (gpu), ?, commit ?, 200 device s, side by " \
         "side in job programs-x" in runs
  assert "510 s on GPUs (2 jobs)" in runs  # 300 alone + the job's longest, 210


@pytest.mark.parametrize("chunks_done, cut", [(10, None), (7, (7, 10)), (None, (6, 10))])
def test_a_run_evaluated_at_a_few_chunks_is_cut_only_if_it_stopped_early(tmp_path,
                                                                      chunks_done, cut):
  """BC's curves have 6 points of its program's 10 chunks (--eval-points): its eval.json's
  chunks_done says whether a time limit stopped it; rows without one count the points."""
  root = make_tree(tmp_path / "results", tasks=("hopper",))
  path = root / "hopper" / "bc" / "eval.json"
  path.write_text(json.dumps(dict(json.loads(path.read_text()), program="bc",
                                  chunks_done=chunks_done)))
  run_path = root / "hopper" / "run.json"
  run_path.write_text(json.dumps(dict(json.loads(run_path.read_text()),
                                      programs={"bc": {"config": {"chunks": 10}}})))
  assert report.load_results(root)["hopper"].methods["bc"].cut == cut


def test_report_marks_only_the_merged_run_that_stopped(tmp_path):
  root = make_tree(tmp_path / "results", tasks=("hopper",))
  source = {"device": "h100", "date": "2026-12-14", "commit": "c1", "command": "x"}
  run = {"task": "hopper", "complete": False,
         "programs": {"cgail": {"run_wall_s": 10.0}, "bc": {"run_wall_s": 5.0}},
         "sources": [dict(source, programs=["cgail"], complete=False),
                     dict(source, commit="c2", programs=["bc"], complete=True)]}
  (root / "hopper" / "run.json").write_text(json.dumps(run))
  lines = report.render_report(report.load_results(root)).split("# Runs\n\n")[1].splitlines()
  assert lines[0] == ("- hopper (cgail): device h100, 2026-12-14, commit c1, 10 device s "
                      "(incomplete: stopped before all its programs ran)")
  assert lines[1] == "- hopper (bc): device h100, 2026-12-14, commit c2, 5 device s"
  for s in run["sources"]:  # a tree merged before sources kept the flag: said per task
    del s["complete"]
  (root / "hopper" / "run.json").write_text(json.dumps(run))
  lines = report.render_report(report.load_results(root)).split("# Runs\n\n")[1].splitlines()
  assert "(incomplete" not in "\n".join(lines) and lines[2] == (
      "- hopper: one of these runs stopped before all its programs ran")
