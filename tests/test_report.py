"""Table 1 / Figure 1 report: numbers checked against hand-worked values and direct numpy, on
a small synthetic results tree (two tasks, 5 seeds). CPU only, no training.

rliable's IQM is ``scipy.stats.trim_mean(scores, proportiontocut=0.25, axis=None)`` over the
flattened scores: it cuts ``int(0.25 * n)`` values from each end, so 1 of 5 seeds (the mean of
the middle 3) and 2 of 10 (two tasks pooled).
"""

import importlib.util
import json
import sys

import numpy as np
import pytest

from cgail_jax.host import cli
from paper import report

from conftest import ROOT

SEEDS = [0, 1, 2, 3, 4]
REFS = {"hopper": (-50.0, 60.0, 2650.0, 20.0), "ant": (-350.0, 30.0, 2450.0, 110.0)}
# Hopper C-GAIL k=2: hand-chosen returns, normalised (r + 50) / 2700 = 0.2, 0.7, 0.9, 1.0, 1.6:
# mean 2326, std (ddof=0) 1224.26; normalised mean 0.88, IQM (0.7 + 0.9 + 1.0) / 3 = 0.8667.
HOPPER_K2 = [490.0, 1840.0, 2380.0, 2650.0, 4270.0]
STEPS = [0, 1000, 2000, 3000, 4000, 5000]
SEED_OFFSETS = np.array([-0.02, -0.01, 0.0, 0.01, 0.02])  # sum 0: the seed mean is the design
# Seed-mean normalised curves: k=2 is above 0.9 at 2000, dips at 3000 and stays above from
# 4000 on (wall s = 10 * steps / 1000 + seed, so 42 s mean there); GAIL ends below: "never".
K2_CURVE = [0.0, 0.5, 0.95, 0.85, 0.92, 1.0]
GAIL_CURVE = [0.0, 0.3, 0.6, 0.95, 0.8, 0.85]


def load_experiment():
  spec = importlib.util.spec_from_file_location("experiments_report",
                                                ROOT / "experiments" / "report.py")
  module = importlib.util.module_from_spec(spec)
  sys.modules[spec.name] = module  # dataclasses look their module up here
  spec.loader.exec_module(module)
  return module


def to_return(task, score):
  lo, _, hi, _ = REFS[task]
  return lo + np.asarray(score, np.float64) * (hi - lo)


def write_method(task_dir, name, method, k, label, returns, curve=None):
  d = task_dir / name
  d.mkdir(parents=True)
  (d / "eval.json").write_text(json.dumps({
      "method": method, "k": k, "label": label, "seeds": SEEDS, "returns": list(returns),
      "return_stds": [1.0] * len(SEEDS), "wall_s": 100.0, "env_steps": STEPS[-1]}))
  if curve is not None:
    lines = ["seed,env_steps,wall_s,return"]
    for seed, offset in zip(SEEDS, SEED_OFFSETS):
      for step, score in zip(STEPS, curve):
        ret = to_return(task_dir.name, score + offset)
        lines.append(f"{seed},{step},{10 * step / 1000 + seed},{float(ret)!r}")
    (d / "curves.csv").write_text("\n".join(lines) + "\n")


def make_tree(root, tasks=("hopper", "ant")):
  for task in tasks:
    t = root / task
    t.mkdir(parents=True)
    rm, rs, em, es = REFS[task]
    (t / "reference.json").write_text(json.dumps({
        "random_return_mean": rm, "random_return_std": rs,
        "expert_return_mean": em, "expert_return_std": es}))
    (t / "run.json").write_text(json.dumps({"task": task, "device": "cpu", "wall_s": 1.0,
                                            "device_s": 1.0, "commit": "abc", "config": {}}))
    k2 = HOPPER_K2 if task == "hopper" else to_return(task, [1.0, 0.95, 1.05, 0.9, 1.1])
    write_method(t, "cgail_k2", "cgail", 2.0, "C-GAIL k=2", k2, K2_CURVE)
    write_method(t, "cgail_k10", "cgail", 10.0, "C-GAIL k=10", to_return(task, [0.9] * 5),
                 K2_CURVE)
    write_method(t, "cgail_k0.1", "cgail", 0.1, "C-GAIL k=0.1", to_return(task, [0.8] * 5))
    write_method(t, "gail", "gail", None, "GAIL", to_return(task, [0.5, 0.6, 0.7, 0.8, 0.9]),
                 GAIL_CURVE)
    if task == "hopper":  # BC on one task only; its curves count gradient steps
      write_method(t, "bc", "bc", None, "BC", to_return(task, [0.1, 0.2, 0.3, 0.4, 0.5]),
                   K2_CURVE)
  (root / "dynamics").mkdir()  # experiments/dynamics.py's folder: not a task
  (root / "dynamics" / "phase_gail.png").write_bytes(b"")
  return root


def section(text, heading):
  """The markdown table under the heading that starts with ``heading``, as label -> cells."""
  block = text.split("# " + heading, 1)[1].split("\n# ", 1)[0]
  rows = [line.strip("|").split("|") for line in block.splitlines() if line.startswith("|")]
  return {r[0].strip(): [c.strip() for c in r[1:]] for r in rows if r[0].strip() != "---"}


@pytest.fixture
def written(tmp_path, capsys):
  exp = load_experiment()
  root = make_tree(tmp_path / "results")
  args = exp.Args(results=root)
  paths = exp.main(args)
  return exp, args, paths, capsys.readouterr().out


def test_table1_raw_returns(written):
  _, _, paths, stdout = written
  text = paths[0].read_text()
  assert stdout.startswith(text)  # the tables are printed too
  table = section(text, "Table 1")
  assert list(table) == ["Method", "Random", "Expert", "C-GAIL k=0.1", "C-GAIL k=2",
                         "C-GAIL k=10", "GAIL", "BC"]  # k by value, not by folder name
  assert table["Method"] == ["Ant", "Hopper"]  # paper column order; dynamics/ skipped
  assert table["Random"] == ["-350 ± 30", "-50 ± 60"]
  assert table["Expert"] == ["2450 ± 110", "2650 ± 20"]
  assert table["C-GAIL k=2"][1] == "2326 ± 1224"  # hand-worked above
  ant = to_return("ant", [1.0, 0.95, 1.05, 0.9, 1.1])
  assert table["C-GAIL k=2"][0] == f"{ant.mean():.0f} ± {ant.std():.0f}" == "2450 ± 198"
  assert table["BC"] == ["—", "760 ± 382"]  # 2700 * (0.3, std 0.1414) - 50; not on ant


def test_normalised_table_mean_iqm_ci(written):
  text = written[2][0].read_text()
  table = section(text, "Normalised")
  assert table["Method"] == ["Ant", "Hopper", "All tasks"]
  scores_hopper = (np.array(HOPPER_K2) + 50.0) / 2700.0
  direct_iqm = np.sort(scores_hopper)[1:4].mean()  # 5 values: drop the lowest and highest
  assert direct_iqm == pytest.approx(0.8667, abs=1e-4)
  assert report.point_iqm(scores_hopper) == pytest.approx(direct_iqm, abs=1e-12)
  assert report.iqm(scores_hopper) == pytest.approx(direct_iqm, abs=1e-12)
  mean_iqm, ci = table["C-GAIL k=2"][1].split(" [")
  assert mean_iqm == "0.88 / 0.87"
  lo, hi = map(float, ci.rstrip("]").split(", "))
  assert scores_hopper.min() <= lo < direct_iqm < hi <= scores_hopper.max()
  assert (lo, hi) == pytest.approx(report.bootstrap_ci([scores_hopper]), abs=0.005)
  # Pooled over both tasks: 10 scores, int(2.5) = 2 cut from each end.
  pooled = np.concatenate([(to_return("ant", [1.0, 0.95, 1.05, 0.9, 1.1]) + 350) / 2800,
                           scores_hopper])
  assert table["C-GAIL k=2"][2].startswith(
      f"{pooled.mean():.2f} / {np.sort(pooled)[2:8].mean():.2f} [")
  assert table["C-GAIL k=10"][0] == "0.90 / 0.90 [0.90, 0.90]"  # equal seeds: a point
  assert table["BC"][0] == "—" and table["BC"][2] == "—"  # not on ant: nothing pooled


def test_learning_speed_table(written):
  table = section(written[2][0].read_text(), "Learning speed")
  assert table["C-GAIL k=2"] == ["4,000 (42 s)", "4,000 (42 s)"]  # not 2000: it dips after
  assert table["GAIL"] == ["never", "never"]
  assert table["C-GAIL k=0.1"] == ["—", "—"]  # no curves
  assert table["BC"] == ["—", "4,000 gradient steps (42 s)"]  # not env steps


def test_oscillation_table(written):
  table = section(written[2][0].read_text(), "Oscillation")
  # last 20%: steps >= 0.8 x 5000, i.e. 4000 and 5000; a seed's offset is constant, so
  # every seed's std is the design curve's there
  k2 = float(np.std(K2_CURVE[-2:]))
  gail = float(np.std(GAIL_CURVE[-2:]))
  assert (k2, gail) == pytest.approx((0.04, 0.025))
  assert table["C-GAIL k=2"] == [f"{k2:.3f} ± 0.000"] * 2
  assert table["GAIL"] == [f"{gail:.3f} ± 0.000"] * 2
  assert table["C-GAIL k=0.1"] == ["—", "—"]  # no curves


def test_figure_is_a_png(written):
  png = written[2][1].read_bytes()
  assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_replaces_its_own_output_and_refuses_others_without_force(written, capsys):
  exp, args, paths, _ = written
  first = [p.read_bytes() for p in paths]
  assert exp.main(args) == paths  # its own table1.md: regenerated, byte for byte
  assert [p.read_bytes() for p in paths] == first
  paths[0].write_text("# notes by hand\n")
  before = paths[0].stat().st_mtime_ns
  with pytest.raises(FileExistsError, match="table1.md"):
    exp.main(args)
  assert cli.guarded(lambda: exp.main(args)) == 2
  err = capsys.readouterr().err
  assert err.count("\n") == 1 and err.startswith("error: ") and "--force" in err
  assert paths[0].stat().st_mtime_ns == before
  assert exp.main(exp.Args(results=args.results, force=True)) == paths


def test_one_task_and_separate_out(tmp_path, capsys):
  exp = load_experiment()
  root = make_tree(tmp_path / "results", tasks=("hopper",))
  table_path, figure_path = exp.main(exp.Args(results=root, out=tmp_path / "out"))
  assert table_path.parent == tmp_path / "out" and figure_path.stat().st_size > 0
  text = table_path.read_text()
  assert section(text, "Table 1")["Method"] == ["Hopper"]
  assert section(text, "Normalised")["Method"] == ["Hopper"]  # no pooled column
  assert not (root / report.TABLE_NAME).exists()


def test_a_run_stopped_before_its_last_chunk_is_marked(tmp_path, capsys):
  """run.json's program asked for more chunks than curves.csv has: a dagger on that cell
  (and on the pooled one), and a footnote with where it stopped; full runs stay unmarked."""
  exp = load_experiment()
  root = make_tree(tmp_path / "results")
  for task, chunks in (("hopper", len(STEPS) + 4), ("ant", len(STEPS))):
    for name in ("cgail_k2", "gail", "bc")[:3 if task == "hopper" else 2]:  # BC: hopper's
      path = root / task / name / "eval.json"
      path.write_text(json.dumps(dict(json.loads(path.read_text()), program="cgail")))
    run_path = root / task / "run.json"
    run = json.loads(run_path.read_text())
    run_path.write_text(json.dumps(dict(run, programs={"cgail": {"config": {"chunks": chunks}}})))
  text = exp.main(exp.Args(results=root))[0].read_text()
  table, scores = section(text, "Table 1"), section(text, "Normalised")
  assert table["C-GAIL k=2"] == [table["C-GAIL k=2"][0], "2326 ± 1224 †"]
  assert not table["C-GAIL k=2"][0].endswith("†")  # ant asked for the 6 chunks it has
  assert not table["C-GAIL k=10"][1].endswith("†")  # no program entry: unknown, unmarked
  assert scores["C-GAIL k=2"][1].endswith("]" + report.CUT_MARK)
  assert scores["C-GAIL k=2"][2].endswith(report.CUT_MARK)  # pooled over a cut cell
  assert not scores["C-GAIL k=10"][2].endswith(report.CUT_MARK)
  assert ("- Hopper: C-GAIL k=2 after 6 of 10 chunks (5,000 env steps); GAIL after 6 of 10 "
          "chunks (5,000 env steps); BC after 6 of 10 chunks (5,000 gradient steps)") in text
  assert "- Ant:" not in text


def test_missing_eval_json_names_the_file(tmp_path, capsys):
  root = make_tree(tmp_path / "results", tasks=("hopper",))
  (root / "hopper" / "airl").mkdir()
  missing = root / "hopper" / "airl" / "eval.json"
  with pytest.raises(FileNotFoundError, match="airl/eval.json"):
    report.load_results(root)
  exp = load_experiment()
  assert cli.guarded(lambda: exp.main(exp.Args(results=root))) == 2
  assert capsys.readouterr().err == f"error: {missing}: missing\n"


@pytest.mark.parametrize("edit, message", [
    (lambda d: (d / "hopper/reference.json").unlink(), "hopper/reference.json: missing"),
    (lambda d: (d / "hopper/gail/eval.json").write_text("{"), "gail/eval.json: not valid JSON"),
    (lambda d: (d / "hopper/gail/eval.json").write_text(
        json.dumps({"method": "ppo", "label": "x", "seeds": [0], "returns": [1.0]})),
     "gail/eval.json: method must be one of"),
    (lambda d: (d / "hopper/gail/eval.json").write_text(
        json.dumps({"method": "gail", "label": "x", "seeds": [0, 1], "returns": [1.0]})),
     "one entry per seed"),
    (lambda d: (d / "hopper/gail/curves.csv").write_text("seed,env_steps,return\n0,0,1\n"),
     "gail/curves.csv: lacks columns \\['wall_s'\\]"),
    (lambda d: (d / "hopper/gail/curves.csv").write_text(
        "seed,env_steps,wall_s,return\n0,0,0,1\n"), "differ from eval.json"),
])
def test_invalid_files_name_the_file(tmp_path, edit, message):
  root = make_tree(tmp_path / "results", tasks=("hopper",))
  edit(root)
  with pytest.raises((ValueError, FileNotFoundError), match=message):
    report.load_results(root)


def test_no_tasks(tmp_path):
  with pytest.raises(FileNotFoundError, match="no such results directory"):
    report.load_results(tmp_path / "nope")
  (tmp_path / "dynamics").mkdir()
  with pytest.raises(ValueError, match="no task directories"):
    report.load_results(tmp_path)


def claims_tables(text):
  """The claims section's three tables, each as label -> cells."""
  block = text.split("# The paper's claims", 1)[1]
  tables, rows = [], None
  for line in block.splitlines():
    if line.startswith("| Comparison"):
      rows = {}
      tables.append(rows)
    elif line.startswith("|") and rows is not None and not line.startswith("| ---"):
      cells = [c.strip() for c in line.strip("|").split("|")]
      rows[cells[0]] = cells[1:]
  return tables


def test_the_papers_claims_are_answered_with_differences_and_intervals(tmp_path):
  root = make_tree(tmp_path / "results")
  results = report.load_results(root)
  text = report.render_report(results, threshold=0.75)
  final, reach, osc = claims_tables(text)
  hopper = results["hopper"]
  norm = lambda name: report.normalize(hopper.reference, hopper.methods[name].returns)
  # 1: C-GAIL k=2 (0.88) against GAIL (0.7) on Hopper, the CI from the seeds of each
  lo, hi = report.difference_ci(norm("cgail_k2"), norm("gail"))
  assert final["C-GAIL k=2 − GAIL"][1] == f"+0.18 [{lo:+.2f}, {hi:+.2f}]"
  lo, hi = report.difference_ci(norm("cgail_k10"), norm("bc"))
  assert final["C-GAIL k=10 − BC"] == ["—", f"+0.60 [{lo:+.2f}, {hi:+.2f}]"]  # Hopper only
  assert 0.5 > lo > 0.4 and 0.7 < hi < 0.8  # BC's seeds 0.1-0.5 resampled, k=10's all 0.9
  # 2: with the threshold at 0.75 every seed of k=2 stays above it from 2000 steps, every
  # seed of GAIL from 3000 (each seed's curve is the design curve plus its offset)
  np.testing.assert_array_equal(report.seed_reaching(
      hopper.methods["cgail_k2"].curves, hopper.reference, 0.75), [2000.0] * 5)
  np.testing.assert_array_equal(report.seed_reaching(
      hopper.methods["gail"].curves, hopper.reference, 0.75), [3000.0] * 5)
  assert reach["C-GAIL k=2 − GAIL"] == ["-1,000 [-1,000, -1,000] (5/5 vs 5/5)"] * 2
  assert reach["C-GAIL k=0.1 − GAIL"] == ["—", "—"]  # no curves
  # 3: the std from the first evaluation above 0.75 on: k=2's last four points, GAIL's three
  k2, gail = np.std(K2_CURVE[2:]), np.std(GAIL_CURVE[3:])
  assert osc["C-GAIL k=2 − GAIL"] == [f"{k2 - gail:+.3f} [{k2 - gail:+.3f}, "
                                      f"{k2 - gail:+.3f}] (5/5 vs 5/5)"] * 2
  # the tallies: claim 2 holds in all four comparisons that have curves (k=2, k=10 x 2 tasks)
  assert "4 of 4 comparisons hold it" in text.split("2. C-GAIL reaches", 1)[1]


