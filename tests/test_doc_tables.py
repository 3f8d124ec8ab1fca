"""Documents' tables about committed runs against the runs' files (experiments/paper/
doc_tables.py, run_files.py, table_stats.py; experiments/summarize.py), and the summariser
itself on small hand-made run directories whose every number is worked out here. No jax."""

import importlib.util
import json
import sys
from pathlib import Path

import pytest

from cgail_jax.host import cli
from paper import doc_tables, run_files
from paper.run_files import SummaryError

from conftest import ROOT

# ---------------------------------------------------------------------------------------
# The committed documents


def _results_readmes() -> list[Path]:
  """Every README under results/ but results/README.md, the index of the folders."""
  return sorted(p for p in (ROOT / "results").rglob("README.md") if p.parent != ROOT / "results")


def test_every_table_in_a_document_matches_the_files_of_its_runs():
  docs = doc_tables.documents(ROOT)
  assert ROOT / "README.md" in docs
  assert ROOT / "results" / "warm_start" / "README.md" in docs
  stale = {str(d.relative_to(ROOT)): doc_tables.stale(d) for d in docs}
  stale = {d: diff for d, diff in stale.items() if diff}
  assert not stale, ("tables that differ from their runs' files (python experiments/"
                     "summarize.py rewrites them):\n" + "\n".join(stale.values()))


def test_a_document_that_names_the_marker_in_prose_holds_no_block(tmp_path):
  (tmp_path / "index.md").write_text("Tables sit between `<!-- summary ... -->` markers.\n")
  (tmp_path / "run.md").write_text("<!-- summary claims run -->\n<!-- /summary -->\n")
  assert doc_tables.documents(tmp_path) == [tmp_path / "run.md"]


def test_results_readmes_and_the_readme_results_have_no_table_outside_a_summary_block():
  unchecked = {str(p.relative_to(ROOT)): doc_tables.unchecked_tables(p.read_text())
               for p in _results_readmes()}
  readme = (ROOT / "README.md").read_text()
  results = readme[readme.index("## Results"):]
  results = results[:results.index("\n## ", 1)]
  unchecked["README.md, Results"] = doc_tables.unchecked_tables(results)
  unchecked = {p: lines for p, lines in unchecked.items() if lines}
  assert not unchecked, f"table rows no summary block checks (file: line numbers): {unchecked}"


# ---------------------------------------------------------------------------------------
# A hand-made run directory: 2 k x 2 seeds, 3 evaluations
#
# normalised scores per run at 100, 200, 300 env steps (the last is eval.json's):
#   k=0 seed 0: 0.2 0.8 0.9     k=0 seed 1: 0.4 1.0 0.7
#   k=10 seed 0: 0.5 0.9 1.0    k=10 seed 1: 0.7 0.95 0.96
# seed means: k=0 0.3 0.9 0.8; k=10 0.6 0.925 0.98. Loop clock 10, 14, 19 s.

SCORES = {"k=0,seed=0": [0.2, 0.8, 0.9], "k=0,seed=1": [0.4, 1.0, 0.7],
          "k=10,seed=0": [0.5, 0.9, 1.0], "k=10,seed=1": [0.7, 0.95, 0.96]}
ENTROPY = {"k=0,seed=0": 1.5, "k=0,seed=1": -2.0, "k=10,seed=0": 0.25, "k=10,seed=1": 0.75}


def make_run(d: Path, chunks: int = 4) -> Path:
  d.mkdir(parents=True)
  runs = []
  for label, scores in SCORES.items():
    f = run_files.parse_label(label)
    runs.append({"k": float(f["k"]), "seed": int(f["seed"]), "normalized_score": scores[-1],
                 "return_mean": 0.0, "return_std": 0.0})
  (d / "eval.json").write_text(json.dumps({
      "algo": "cgail", "chunks": chunks, "chunks_done": 3, "steps_per_run": 300,
      "commit": "0123456789abcdef", "task": "hopper", "device": "1x cpu (cpu)",
      "runs": runs}))
  header = ["env_steps", "eval/normalized_score"]
  header += [f"eval/normalized_score[{label}]" for label in SCORES]
  header += [f"ppo/entropy[{label}]" for label in SCORES] + ["time/wall_s"]
  lines = [",".join(f'"{h}"' if "," in h else h for h in header)]
  for i, (steps, clock) in enumerate(zip((100, 200, 300), (10.0, 14.0, 19.0))):
    row = [steps, 0.0] + [s[i] for s in SCORES.values()]
    row += [ENTROPY[label] if i == 2 else "" for label in SCORES] + [clock]
    lines.append(",".join(str(x) for x in row))
  (d / "metrics.csv").write_text("\n".join(lines) + "\n")
  (d / "config.json").write_text(json.dumps({"recipe": {"init_from_bc": 100, "ppo": {
      "policy_min_std": 0.001}, "matmul_precision": None}, "args": {}}))
  (d / "start.json").write_text(json.dumps({"runs": [
      {"run": label, "normalized_score": s} for label, s in
      zip(SCORES, (0.5, 0.75, 0.5, 0.75))]}))
  return d


def render(spec: str, folder: Path) -> str:
  return doc_tables.render(doc_tables.parse_spec(spec), folder)


def rows(table: str) -> list[list[str]]:
  return [[c.strip() for c in line.strip("|").split("|")] for line in table.splitlines()[2:]]


def test_grid_gives_seed_mean_and_lowest_seed_and_the_programs_facts(tmp_path):
  make_run(tmp_path / "hopper")
  (tmp_path / "job.txt").write_text("run.py walker2d: exit 0 at 7 s\n"
                                    "run.py hopper: exit 124 at 31 s\n")
  table = render("grid cols=chunks,wall,loop_s,commit,precision\n"
                 "hopper | job=job.txt", tmp_path)
  header = table.splitlines()[0]
  assert "k = 0 (GAIL)" in header and "k = 10" in header
  # k=0: (0.9 + 0.7) / 2 = 0.8, lowest 0.7; k=10: (1.0 + 0.96) / 2 = 0.98, lowest 0.96
  assert rows(table) == [["hopper", "3 of 4 (0.0003M)", "31", "19", "0123456", "default",
                          "0.800 (0.700)", "0.980 (0.960)"]]


def test_seeds_option_and_the_other_final_cells(tmp_path):
  make_run(tmp_path / "r")
  table = render("grid cell=mean_seeds digits=2\nr | seeds=1 | label=seed 1", tmp_path)
  assert rows(table) == [["seed 1", "0.70 (0.70)", "0.96 (0.96)"]]
  table = render("transpose cell=mean_std digits=2 groups=k=10\nr", tmp_path)
  assert rows(table) == [["k = 10", "0.98 ± 0.02"]]
  table = render("grid cell=mean_range digits=1 r", tmp_path)  # one line, no source lines
  assert rows(table) == [["r", "0.8 (0.7 to 0.9)", "1.0 (1.0 to 1.0)"]]


def test_curve_statistics_against_the_hand_worked_curves(tmp_path):
  make_run(tmp_path / "r")
  table = render("groups cols=stays:0.85,min_mean:200,min_run,peak,means:50%,above:0.85,"
                 "reach:0.85,low_after:0.85,chunk_s,first_chunk_s digits=2\nr", tmp_path)
  # k=0 means 0.3 0.9 0.8: >= 0.85 at 200 but not at 300 -> never; lowest mean from 200 on
  # 0.8 at 300; lowest run 0.2 (seed 0 at 100); peak 0.9 at 200; from 150 steps (50% of
  # 300) the means span 0.8 to 0.9; 2 of 6 scores above 0.85 (1.0, 0.9); seed 0 first above
  # at 300, seed 1 at 200; after passing, seed 0's lowest is 0.9 and seed 1's 0.7.
  # k=10 means 0.6 0.925 0.98: >= 0.85 from 200; scores above: 0.9 1.0 0.95 0.96; both
  # seeds first above at 200, their lowest after it 0.9 (seed 0) and 0.95 (seed 1).
  assert rows(table) == [
      ["r", "k = 0 (GAIL)", "never", "0.80 at 0.0003M", "0.20 (seed 0, 0.0001M)",
       "0.90 at 0.0002M", "0.80 to 0.90", "2 of 6", "0.0003M 0.0002M", "0.70 to 0.90",
       "4.0 to 5.0", "10.0"],
      ["", "k = 10", "0.0002M", "0.93 at 0.0002M", "0.50 (seed 0, 0.0001M)",
       "0.98 at 0.0003M", "0.93 to 0.98", "4 of 6", "0.0002M 0.0002M", "0.90 to 0.95",
       "", ""]]


def test_curve_layout_both_ways_and_scores_other_than_the_final(tmp_path):
  make_run(tmp_path / "r")
  table = render("curve evals=1,3 digits=2\nr", tmp_path)
  assert table.splitlines()[0] == "| runs | 0.0001M | 0.0003M |"
  assert rows(table) == [["k = 0 (GAIL)", "0.30", "0.80"], ["k = 10", "0.60", "0.98"]]
  table = render("curve rows=evals cell=mean_range digits=1 evals=2\nr", tmp_path)
  assert rows(table) == [["2", "0.0002M", "0.9 (0.8 to 1.0)", "0.9 (0.9 to 0.9)"]]
  assert rows(render("grid score=start cell=mean digits=3\nr", tmp_path)) == [
      ["r", "0.625", "0.625"]]
  assert rows(render("grid score=last:ppo/entropy cell=mean_range digits=2\nr", tmp_path)) == [
      ["r", "-0.25 (-2.00 to 1.50)", "0.50 (0.25 to 0.75)"]]


def test_phase_groups_evaluations_by_the_envs_shared_episode_clock(tmp_path):
  for name in ("r", "s"):
    run = make_run(tmp_path / name)
    config = json.loads((run / "config.json").read_text())
    config["recipe"]["ppo"]["num_envs"] = 2
    (run / "config.json").write_text(json.dumps(config))
  # 100, 200, 300 env steps per run over 2 envs: 50, 100, 150 steps per env; a 40-step
  # clock puts them 10, 20, 30 steps in: quarters 1, 2, 3 (0 is empty). Below 0.6: 0.2,
  # 0.4, 0.5 of the first evaluation's 0.2 0.4 0.5 0.7 (mean 0.45); the second's mean
  # (0.8 + 1.0 + 0.9 + 0.95) / 4 = 0.9125, the third's (0.9 + 0.7 + 1.0 + 0.96) / 4 = 0.89.
  table = render("phase episode=40 stall=0.6 digits=2\nr", tmp_path)
  assert table.splitlines()[0] == ("| run | 0-10 steps in | 10-20 steps in | 20-30 steps in "
                                   "| 30-40 steps in |")
  assert rows(table) == [["r", "—", "3 of 4 stalled, mean 0.45",
                          "0 of 4 stalled, mean 0.91", "0 of 4 stalled, mean 0.89"]]
  # a 100-step clock: 50 is before the first restart; 100 is 0 in, 150 is 50 in
  table = render("phase episode=100 stall=0.6 digits=2\nr s", tmp_path)
  assert rows(table) == [
      ["r", "0 of 4 stalled, mean 0.91", "—", "0 of 4 stalled, mean 0.89", "—"],
      ["s", "0 of 4 stalled, mean 0.91", "—", "0 of 4 stalled, mean 0.89", "—"],
      ["all", "0 of 8 stalled, mean 0.91", "—", "0 of 8 stalled, mean 0.89", "—"]]
  make_run(tmp_path / "no_envs")  # its config.json records no num_envs
  with pytest.raises(SummaryError, match="no num_envs"):
    render("phase\nno_envs", tmp_path)
  with pytest.raises(SummaryError, match="episode="):
    render("phase episode=ten\nr", tmp_path)
  config = json.loads((tmp_path / "s" / "config.json").read_text())
  config["recipe"]["ppo"]["staggered_starts"] = True
  (tmp_path / "s" / "config.json").write_text(json.dumps(config))
  with pytest.raises(SummaryError, match="staggered"):
    render("phase\ns", tmp_path)


def test_a_results_tree_task_and_its_program(tmp_path):
  task = tmp_path / "hopper"
  task.mkdir()
  (task / "reference.json").write_text(json.dumps({
      "random_return_mean": 0.0, "random_return_std": 1.0, "expert_return_mean": 200.0,
      "expert_return_std": 1.0}))
  (task / "run.json").write_text(json.dumps({"programs": {"bc": {
      "config": {"chunks": 2}, "steps_per_run": 400, "train_wall_s": 12.4,
      "run_wall_s": 15.6, "device": "1x NVIDIA H100 80GB HBM3 (gpu)"}}}))
  (task / "bc").mkdir()
  (task / "bc" / "eval.json").write_text(json.dumps({
      "method": "bc", "label": "BC", "seeds": [0, 1], "returns": [100.0, 150.0],
      "program": "bc"}))
  (task / "bc" / "curves.csv").write_text(
      "seed,env_steps,wall_s,return\n0,200,1,20\n0,400,2,100\n1,200,1,60\n1,400,2,150\n")
  table = render("grid cols=chunks,train_s,run_s cell=mean_seeds digits=2\nhopper | program=bc",
                 tmp_path)
  # normalised: 100 / 200 = 0.5, 150 / 200 = 0.75; mean 0.625 (Python rounds it to 0.62)
  assert rows(table) == [["hopper", "2 of 2 (0.0004M)", "12", "16", "0.62 (0.50 0.75)"]]
  assert rows(render("curve digits=2\nhopper", tmp_path)) == [["BC", "0.20", "0.62"]]
  assert rows(render("grid cols=device cell=none hopper", tmp_path)) == [["hopper", "H100"]]


def test_a_generator_control_record(tmp_path):
  (tmp_path / "hopper.json").write_text(json.dumps({
      "steps_per_run": 2_000_000, "wall_s": 377.7, "commit": "b5d26a3", "runs": [
          {"k": 1.0, "alpha": 0.0, "seed": 0, "final": 0.25},
          {"k": 1.0, "alpha": -0.01, "seed": 0, "final": 0.5},
          {"k": 1.0, "alpha": 0.0, "seed": 1, "final": 0.75}]}))
  table = render("grid cols=steps,run_s,commit cell=mean_range digits=2 hopper.json", tmp_path)
  assert table.splitlines()[0].endswith("| k = 1, alpha = 0 | k = 1, alpha = -0.01 |")
  assert rows(table) == [["hopper.json", "2M", "378", "b5d26a3", "0.50 (0.25 to 0.75)",
                          "0.50 (0.50 to 0.50)"]]
  with pytest.raises(SummaryError, match="has no evaluations over training"):
    render("groups cols=stays:0.5 hopper.json", tmp_path)


def test_a_recipe_search_record_row_by_configuration(tmp_path):
  (tmp_path / "res").mkdir()
  (tmp_path / "res" / "s.json").write_text(json.dumps({
      "static": {"gradient_penalty": True}, "steps": [100, 200, 300], "configs": [
          {"scalars": {"grad_penalty": 1.0}, "k": 0.0, "final": 0.4142,
           "final_seeds": [0.401, 0.4274]},
          {"scalars": {}, "k": 10.0, "final": 0.05, "final_seeds": [0.1, 0.0]}]}))
  assert rows(render("search in=res\ns.json", tmp_path)) == [
      ["`res/s.md`", "gradient_penalty=True", "grad_penalty=1", "0", "300 (3)", "0.414",
       "0.40 0.43"],
      ["`res/s.md`", "gradient_penalty=True", "recipe", "10", "300 (3)", "0.050", "0.10 0.00"]]
  with pytest.raises(SummaryError, match="a recipe_search .json, without options"):
    render("search\nres/s.json | label=x", tmp_path)


def test_update_rewrites_only_the_tables_and_a_changed_file_makes_the_document_stale(tmp_path):
  run = make_run(tmp_path / "r")
  doc = tmp_path / "README.md"
  doc.write_text("# Runs\n\nText 0.123 stays.\n\n<!-- summary grid digits=2\nr\n-->\n"
                 "| old |\n|---|\n<!-- /summary -->\n\nMore.\n")
  fresh = doc_tables.update(doc.read_text(), tmp_path)
  assert fresh.startswith("# Runs\n\nText 0.123 stays.\n\n<!-- summary grid digits=2\nr\n-->\n"
                          "| run | k = 0 (GAIL) | k = 10 |\n")
  assert fresh.endswith("| r | 0.80 (0.70) | 0.98 (0.96) |\n<!-- /summary -->\n\nMore.\n")
  assert doc_tables.update(fresh, tmp_path) == fresh
  doc.write_text(fresh)
  assert doc_tables.stale(doc) == ""
  data = json.loads((run / "eval.json").read_text())
  data["runs"][0]["normalized_score"] = 0.5  # k=0 seed 0: the seed mean becomes 0.6
  (run / "eval.json").write_text(json.dumps(data))
  diff = doc_tables.stale(doc)
  assert "-| r | 0.80 (0.70) | 0.98 (0.96) |" in diff
  assert "+| r | 0.60 (0.50) | 0.98 (0.96) |" in diff
  assert doc_tables.unchecked_tables(fresh) == []
  assert doc_tables.unchecked_tables("a\n| x |\n|---|\n```\n| code |\n```\n") == [2, 3]


@pytest.mark.parametrize("spec, message", [
    ("grid\nnowhere", "nowhere: not a run directory"),
    ("grid cols=bogus\nr", "unknown stat 'bogus'"),
    ("grid cell=stays\nr", "stays needs a score"),
    ("grid colour=red\nr", "'colour=red' is not one of"),
    ("grid groups=k=3\nr", "groups ['k=3'] are in no source"),
    ("grid cols=wall\nr", "wall needs the source's job=FILE:WHAT"),
    ("grid\nr | job=nojob.txt", "nojob.txt: missing"),
    ("grid\nr | seeds=7", "no runs with seeds [7]"),
    ("grid score=start\nr | program=cgail", "program= picks a results tree"),
    ("curve evals=9\nr", "there are 3 evaluations"),
    ("grid", "no source"),
])
def test_a_bad_block_names_what_is_wrong(tmp_path, spec, message):
  make_run(tmp_path / "r")
  with pytest.raises(SummaryError, match=message.replace("[", r"\[").replace("]", r"\]")):
    render(spec, tmp_path)


def test_job_lines_take_the_commands_own_time_when_it_is_given(tmp_path):
  job = tmp_path / "job.txt"
  job.write_text("# a comment: exit 9 at 9 s\nrun.py a: exit 0 at 530 s (started at 40 s: 490 s)\n"
                 "run.py b: exit 0 at 12 s\nrun.py b: exit 1 at 14 s\n")
  assert doc_tables.job_seconds(job, "run.py a") == 490
  with pytest.raises(SummaryError, match="2 lines 'run.py b: exit"):
    doc_tables.job_seconds(job, "run.py b")


def load_summarize():
  spec = importlib.util.spec_from_file_location("summarize", ROOT / "experiments" / "summarize.py")
  module = importlib.util.module_from_spec(spec)
  sys.modules[spec.name] = module  # dataclasses look their module up here
  spec.loader.exec_module(module)
  return module


def test_the_cli_writes_checks_and_names_a_bad_document(tmp_path, capsys):
  summarize = load_summarize()
  make_run(tmp_path / "r")
  doc = tmp_path / "README.md"
  doc.write_text("<!-- summary grid digits=2 r -->\n<!-- /summary -->\n")
  with pytest.raises(SystemExit) as stopped:
    summarize.main(summarize.Args(docs=(doc,), check=True))
  assert stopped.value.code == 1
  assert "+| r | 0.80 (0.70) | 0.98 (0.96) |" in capsys.readouterr().out
  assert summarize.main(summarize.Args(docs=(doc,))) == [doc]
  assert summarize.main(summarize.Args(docs=(doc,), check=True)) == []
  (tmp_path / "plain.md").write_text("# no tables\n")
  for bad, message in ((tmp_path / "plain.md", "holds no <!-- summary"),
                       (tmp_path / "missing.md", "no such document")):
    assert cli.guarded(lambda: summarize.main(summarize.Args(docs=(bad,)))) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and err.count("\n") == 1
