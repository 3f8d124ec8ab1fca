"""experiments/reproduce.py on the pointmass probe at a tiny budget: the results tree has the
layout report.py reads, its numbers are the run directories' (GAIL is exactly the k = 0 runs
of the shared C-GAIL program), report.py builds Table 1 and Figure 1 from it, and an
existing tree is refused before anything runs. CPU, under a minute (compilation-bound)."""

import csv
import dataclasses
import importlib.util
import json
import shutil
import sys

import numpy as np
import pytest

from cgail_jax import provenance
from cgail_jax.data import demos
from cgail_jax.host import cli, curves, rundir
from paper import report, reproduce

from conftest import ROOT
from test_report import load_experiment, section

TASK = "pointmass"
SEEDS, NUM_ENVS, CHUNKS = 2, 16, 2
# One PPO iteration and one DAgger round a chunk, each budget rounded up to them: the tests
# read the layout and bookkeeping, not learning.
TOTAL, BC_STEPS, DAGGER_STEPS, WARM_BC = 600, 200, 3_200, 100
WARM_DIRS = {"cgail_warm_k0.1", "cgail_warm_k1", "cgail_warm_k10", "gail_warm"}
METHOD_DIRS = {"cgail_k0.1", "cgail_k1", "cgail_k10", "gail", "airl", "bc", "dagger",
               *WARM_DIRS}
DAGGER_ROLLOUT = 200  # the runner's DAgger steps per env per round


def tiny(tmp, **overrides):
  return reproduce.Args(**{**dict(
      env=TASK, seeds=SEEDS, total_steps=TOTAL, bc_steps=BC_STEPS, dagger_steps=DAGGER_STEPS,
      warm_bc_steps=WARM_BC, num_envs=NUM_ENVS, chunks=CHUNKS, eval_episodes=4, results=tmp / "results",
      runs_dir=tmp / "runs"), **overrides})


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
  tmp = tmp_path_factory.mktemp("reproduce")
  args = tiny(tmp)
  # curves.png (1.6 s a program) is test_runner_pointmass' and test_curves' subject; no test
  # here reads the run directories' pictures
  with pytest.MonkeyPatch.context() as m:
    m.setattr(curves, "plot", lambda *a, **k: None)
    task_dir = reproduce.reproduce(args, command="pytest")
  return args, task_dir


def read_json(path):
  return json.loads(path.read_text())


def read_curves(path):
  with open(path, newline="") as f:
    reader = csv.DictReader(f)
    return reader.fieldnames, list(reader)


def test_tree_has_every_method_with_seeds_and_curves(tree):
  args, task_dir = tree
  assert {d.name for d in task_dir.iterdir() if d.is_dir()} == METHOD_DIRS
  programs = read_json(task_dir / "run.json")["programs"]
  assert {p.name for p in task_dir.iterdir() if p.is_file()} == {
      "run.json", "reference.json", *(f"{name}-metrics.csv" for name in programs)}
  for name in programs:  # each program's run's metrics.csv, as it stands
    assert (task_dir / f"{name}-metrics.csv").read_bytes() == (
        args.runs_dir / name / "metrics.csv").read_bytes()
  # the discriminator's scalars per run beside their mean: one column per (k, seed)
  header, rows = read_curves(task_dir / "cgail-metrics.csv")
  assert len(rows) == CHUNKS
  for k in ("0", "0.1", "1", "10"):
    for seed in range(SEEDS):
      assert f"disc/expert_D[k={k},seed={seed}]" in header
  per_run = [float(rows[-1][f"disc/policy_D[k={k},seed={s}]"])
             for k in ("0", "0.1", "1", "10") for s in range(SEEDS)]
  assert np.mean(per_run) == pytest.approx(float(rows[-1]["disc/policy_D"]), rel=1e-4)
  assert len(set(per_run)) > 1  # runs differ
  for name in METHOD_DIRS:
    ev = read_json(task_dir / name / "eval.json")
    assert ev["seeds"] == list(range(SEEDS))
    assert len(ev["returns"]) == len(ev["return_stds"]) == len(ev["normalized_scores"]) == SEEDS
    assert np.isfinite(ev["returns"]).all()
    header, rows = read_curves(task_dir / name / "curves.csv")
    assert tuple(header) == report.CURVE_COLUMNS
    assert len(rows) == SEEDS * CHUNKS
    for seed, final in zip(ev["seeds"], ev["returns"]):
      mine = [r for r in rows if int(r["seed"]) == seed]
      steps = [int(r["env_steps"]) for r in mine]
      assert steps == sorted(steps) and steps[-1] == ev["steps_per_run"]
      # The final evaluation is the last chunk's; metrics.csv keeps 6 significant digits.
      assert float(mine[-1]["return"]) == pytest.approx(final, rel=1e-5)


def test_reference_is_the_demo_sidecar(tree):
  _, task_dir = tree
  meta = demos.read_meta(TASK)
  ref = read_json(task_dir / "reference.json")
  for key in reproduce.REFERENCE_KEYS:
    assert ref[key] == meta[key]


def test_gail_and_cgail_are_the_shared_programs_runs(tree):
  args, task_dir = tree
  run_dir = args.runs_dir / "cgail"
  config = read_json(run_dir / "config.json")["args"]
  assert (config["algo"], config["k"], config["seeds"]) == ("cgail", "0,0.1,1,10", SEEDS)
  runs = read_json(run_dir / "eval.json")["runs"]
  for name, k in [("gail", 0.0), ("cgail_k0.1", 0.1), ("cgail_k1", 1.0), ("cgail_k10", 10.0)]:
    ev = read_json(task_dir / name / "eval.json")
    mine = sorted((r for r in runs if r["k"] == k), key=lambda r: r["seed"])
    assert ev["returns"] == [r["return_mean"] for r in mine]
    assert ev["normalized_scores"] == [r["normalized_score"] for r in mine]
    assert ev["program"] == "cgail"
  assert read_json(task_dir / "gail" / "eval.json")["method"] == "gail"


def test_the_warm_rows_are_one_program_of_the_same_runs_started_from_bc(tree):
  args, task_dir = tree
  scratch, warm = (read_json(args.runs_dir / p / "config.json")["args"]
                   for p in ("cgail", "cgail_warm"))
  same = ("algo", "k", "seeds", "seed", "num_envs", "chunks", "eval_episodes", "total_steps")
  assert {f: warm[f] for f in same} == {f: scratch[f] for f in same}
  # pointmass has no warm recipe: its own, with the warm recipes' BC warm start
  assert (warm["recipe"], warm["init_from_bc"], scratch["init_from_bc"]) == (
      "scratch", WARM_BC, 0)
  assert (args.runs_dir / "cgail_warm" / "start.json").is_file()  # scored before training
  assert not (args.runs_dir / "cgail" / "start.json").exists()
  runs = read_json(args.runs_dir / "cgail_warm" / "eval.json")["runs"]
  for name, k in [("gail_warm", 0.0), ("cgail_warm_k0.1", 0.1), ("cgail_warm_k10", 10.0)]:
    ev = read_json(task_dir / name / "eval.json")
    mine = sorted((r for r in runs if r["k"] == k), key=lambda r: r["seed"])
    assert ev["returns"] == [r["return_mean"] for r in mine] and ev["k"] == k
    assert (ev["program"], ev["method"]) == ("cgail_warm", name.split("_k")[0])
    assert ev["label"].endswith(", warm-started from BC")
    assert ev["returns"] != read_json(task_dir / name.replace("_warm", "") / "eval.json")[
        "returns"]  # another start, another run


def test_budgets_stay_in_their_units(tree):
  _, task_dir = tree
  steps = {n: read_json(task_dir / n / "eval.json")["steps_per_run"] for n in METHOD_DIRS}
  per_iteration = 2 * 10 * NUM_ENVS  # pointmass PPO: 2 unrolls x 10 steps x envs
  for name in ("cgail_k0.1", "gail", "airl", "cgail_warm_k0.1", "gail_warm"):
    assert TOTAL <= steps[name] < TOTAL + CHUNKS * per_iteration
  assert steps["bc"] == BC_STEPS  # gradient steps
  rounds = steps["dagger"] // (NUM_ENVS * DAGGER_ROLLOUT)
  assert steps["dagger"] == rounds * NUM_ENVS * DAGGER_ROLLOUT and rounds == CHUNKS


def test_run_json_records_the_reproduction(tree):
  args, task_dir = tree
  run = read_json(task_dir / "run.json")
  assert run["task"] == TASK and run["command"] == "pytest"
  assert "device" in run["device_s_note"] and run["device"] and run["commit"]
  programs = run["programs"]
  assert list(programs) == ["bc", "dagger", "airl", "cgail_warm", "cgail"]  # as they ran
  assert run["complete"] is True
  assert run["device_s"] == pytest.approx(sum(p["run_wall_s"] for p in programs.values()),
                                          abs=0.5)
  assert 0 < run["device_s"] <= run["wall_s"]
  for name, p in programs.items():
    assert p["config"] == read_json(args.runs_dir / name / "config.json")["args"]
    assert "solver" in p and p["solver"] is None  # the point mass is not MuJoCo
  assert programs["bc"]["config"]["total_steps"] == BC_STEPS
  assert programs["dagger"]["config"]["total_steps"] == DAGGER_STEPS
  assert programs["cgail_warm"]["methods"] == [
      "cgail_warm_k0.1", "cgail_warm_k1", "cgail_warm_k10", "gail_warm"]
  assert programs["cgail_warm"]["config"]["init_from_bc"] == WARM_BC


def test_every_row_records_the_code_data_and_task_recipe_it_ran(tree):
  here = provenance.source_hashes()
  rows = [read_json(tree[1] / n / "eval.json") for n in METHOD_DIRS]
  assert {(r["code_hash"], r["data_hash"], str(r["hash_notes"])) for r in rows} == {
      (here["code_hash"], here["data_hash"], "{}")}  # one code, one data, for every program
  from paper import task_data  # and the task's own files, read from disk
  assert {r["task_data_hash"] for r in rows} == {
      task_data.hash_from_disk(TASK, ROOT / "data")} != {None}
  recipe = {n: r["recipe_hash"] for n, r in zip(METHOD_DIRS, rows)}
  hashes = lambda p: read_json(tree[0].runs_dir / p / "config.json")["hashes"]["recipe_hash"]
  # one for BC's, DAgger's, AIRL's conditions too; the warm rows' recipe is their own
  assert {recipe[n] for n in METHOD_DIRS - WARM_DIRS} == {hashes("bc")}
  assert {recipe[n] for n in WARM_DIRS} == {hashes("cgail_warm")} != {hashes("bc")}


def test_report_builds_table_and_figure(tree, tmp_path):
  args, _ = tree
  script = load_experiment()
  written = script.main(script.Args(results=args.results, out=tmp_path))
  table = (tmp_path / report.TABLE_NAME).read_text()
  for label in ("Random", "Expert", "C-GAIL k=0.1", "C-GAIL k=1", "C-GAIL k=10", "GAIL",
                "AIRL", "BC", "DAgger", report.BEST_WARM_LABEL, "GAIL, warm-started from BC"):
    assert f"| {label} |" in table.split("# The paper's claims")[0]
  claims = table.split("# The paper's claims")[1].split("# Provenance")[0]
  assert "warm-started" not in claims.replace(report.WARM_NOTE, "")  # the paper's rows only
  assert claims.count("| C-GAIL k=10 − GAIL |") == 3 and report.WARM_NOTE in claims
  provenance_row = next(l for l in table.splitlines() if l.startswith(f"| {TASK} | 11 of 11"))
  assert "(from scratch); `" in provenance_row and provenance_row.endswith(
      " (warm-started) |")  # each group's recipe hash
  png = tmp_path / report.FIGURE_NAME
  assert written == [tmp_path / report.TABLE_NAME, png]
  assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_figure1_plots_each_curve_against_env_steps_and_beside_it_wall_seconds(tree):
  from paper import figure, results_tree, stats
  _, task_dir = tree
  tr = results_tree.load_task(task_dir)
  fig = figure.figure1({TASK: tr})
  env_ax, wall_ax = [ax for ax in fig.axes if ax.axison]
  assert (env_ax.get_xlabel(), wall_ax.get_xlabel()) == ("environment steps",
                                                          "wall-clock seconds")
  plotted = [m for m in tr.methods.values() if m.method in figure.FIGURE_METHODS]
  labelled = [line for line in env_ax.get_lines() if not line.get_label().startswith("_")]
  assert len(plotted) == 4 == len(labelled)  # C-GAIL's three k and GAIL, from scratch
  for m, env_line, wall_line in zip(plotted, env_ax.get_lines(), wall_ax.get_lines()):
    c = stats.mean_curve(m.curves, tr.reference)
    assert env_line.get_label() == wall_line.get_label() == m.label + results_tree.mark(m)
    np.testing.assert_array_equal(env_line.get_xdata(), c.env_steps)
    np.testing.assert_array_equal(wall_line.get_xdata(), c.wall_s)
    np.testing.assert_array_equal(wall_line.get_ydata(), c.mean)
  assert c.wall_s[-1] > c.wall_s[0] > 0  # the program's clock, not its steps


def test_collect_rebuilds_the_tree_from_the_run_directories(tree, tmp_path, capsys):
  args, task_dir = tree
  again = reproduce.reproduce(dataclasses.replace(args, collect=True,
                                                  results=tmp_path / "results"),
                              command="pytest --collect")
  assert sorted(p.name for p in again.iterdir()) == sorted(p.name for p in task_dir.iterdir())
  run, first = read_json(again / "run.json"), read_json(task_dir / "run.json")
  assert run["collected"] is True and first["collected"] is False and run["complete"] is True
  assert list(run["programs"]) == list(first["programs"])
  for name in METHOD_DIRS:  # the same numbers; wall_s is now the runs' training time
    a, b = (read_json(t / name / "eval.json") for t in (task_dir, again))
    assert b["wall_s"] == run["programs"][b["program"]]["train_wall_s"]
    assert {k: v for k, v in a.items() if k != "wall_s"} == {
        k: v for k, v in b.items() if k != "wall_s"}
    assert (again / name / "curves.csv").read_text() == (task_dir / name / "curves.csv").read_text()
  for name, p in run["programs"].items():
    config = read_json(args.runs_dir / name / "config.json")
    assert p["config"] == config["args"] == first["programs"][name]["config"]
    assert p["run_commits"] == {"first_session": config["commit"],
                                "last_session": read_json(args.runs_dir / name / "eval.json")[
                                    "commit"]}
    wall = rundir.read_metrics(args.runs_dir / name)["time/wall_s"]
    assert p["train_wall_s"] == wall[-1] and p["run_wall_s"] == round(wall[-1], 1)
  assert run["device_s"] == run["wall_s"] == pytest.approx(
      sum(p["train_wall_s"] for p in run["programs"].values()), abs=0.5)
  assert run["commit"] == first["commit"] and run["collected_by"]["commit"]
  assert "C-GAIL k=10" in capsys.readouterr().out  # the summary


def test_collect_takes_a_finished_run_kept_without_its_checkpoints(tree, tmp_path):
  """A committed copy of a run (config.json, eval.json, metrics.csv: results/from_scratch/<task>)
  gives the rows the whole run directory gives."""
  args, task_dir = tree
  for program in ("cgail", "bc"):
    _copy_run(args.runs_dir, tmp_path / "runs", program,
              only=("config.json", "eval.json", "metrics.csv"))
  again = reproduce.reproduce(tiny(tmp_path, collect=True, methods=("cgail", "gail", "bc")))
  for name in ("gail", "cgail_k10", "bc"):
    a, b = (read_json(t / name / "eval.json") for t in (task_dir, again))
    assert {k: v for k, v in a.items() if k not in ("wall_s", "run_dir")} == {
        k: v for k, v in b.items() if k not in ("wall_s", "run_dir")}
    assert (again / name / "curves.csv").read_text() == (task_dir / name / "curves.csv").read_text()


def _copy_run(tree_runs, root, program, as_name=None, only=None):
  """``tree_runs/program`` copied to ``root/(as_name or program)`` (just the files ``only``)."""
  target = root / (as_name or program)
  if only is None:
    shutil.copytree(tree_runs / program, target)
  else:
    target.mkdir(parents=True)
    for name in only:
      shutil.copy(tree_runs / program / name, target / name)
  return target


def _stale(run_dir):
  ev = read_json(run_dir / "eval.json")
  (run_dir / "eval.json").write_text(json.dumps(dict(ev, chunks_done=CHUNKS - 1)))


@pytest.mark.parametrize("setup, overrides, message", [
    (lambda src, dst: _copy_run(src, dst, "bc"), dict(methods=("bc", "airl")),
     "runs/airl: not found; --collect needs the airl program's run (run it first, or drop airl "
     "from --methods)"),
    (lambda src, dst: (_copy_run(src, dst, "bc") / "eval.json").unlink(), dict(methods=("bc",)),
     "runs/bc/eval.json: not found"),
    (lambda src, dst: _copy_run(src, dst, "bc", as_name="airl"), dict(methods=("airl",)),
     "runs/airl/config.json: not the airl program's run: algo 'bc', not 'airl'"),
    (lambda src, dst: _copy_run(src, dst, "cgail", only=("config.json", "eval.json")),
     dict(methods=("cgail",)), "k '0,0.1,1,10', not '0.1,1,10'"),
    (lambda src, dst: _stale(_copy_run(src, dst, "bc", only=("config.json", "eval.json"))),
     dict(methods=("bc",)), "runs/bc: no checkpoint: the run stopped before its first chunk"),
    (lambda src, dst: _copy_run(src, dst, "cgail", as_name="cgail_warm",
                                only=("config.json", "eval.json")),
     dict(methods=("gail_warm", "cgail_warm")),
     f"runs/cgail_warm/config.json: not the cgail_warm program's run: init_from_bc 0, not "
     f"{WARM_BC}"),
    (lambda src, dst: _copy_run(src, dst, "bc"), dict(methods=("bc",), seeds=SEEDS + 1),
     f"seeds {SEEDS}, not {SEEDS + 1}"),
    (lambda src, dst: _stale(_copy_run(src, dst, "bc")), dict(methods=("bc",)),
     f"runs/bc: eval.json is older than the last checkpoint (chunk {CHUNKS}): the run was "
     "stopped mid-chunk; finish it with experiments/run.py --resume "),
    (lambda src, dst: _copy_run(src, dst, "bc") and (dst.parent / "results" / TASK).mkdir(
        parents=True), dict(methods=("bc",)), "results exist (pass --force"),
])
def test_collect_refuses_what_is_not_the_programs_finished_run(tree, capsys, tmp_path, setup,
                                                               overrides, message):
  args, _ = tree
  setup(args.runs_dir, tmp_path / "runs")
  before = sorted(tmp_path.rglob("*"))
  code = cli.guarded(lambda: reproduce.reproduce(tiny(tmp_path, collect=True, **overrides)))
  err = capsys.readouterr().err.strip().splitlines()
  assert code == cli.EXIT_USAGE and len(err) == 1
  assert err[0].startswith(f"error: {tmp_path}/") and message in err[0], err[0]
  assert sorted(tmp_path.rglob("*")) == before  # nothing was written


def bc_dagger_script():
  spec = importlib.util.spec_from_file_location("benchmarks_bc_dagger_for_reproduce",
                                                ROOT / "benchmarks" / "bc_dagger.py")
  module = importlib.util.module_from_spec(spec)
  sys.modules[spec.name] = module
  spec.loader.exec_module(module)
  return module


def test_bc_dagger_table_from_results_reads_the_table1_runs(tree, capsys, tmp_path):
  args, task_dir = tree
  script = bc_dagger_script()
  script.main(script.Args(tasks=(TASK,), from_results=args.results, save=False,
                          scratch=tmp_path / "scratch"))
  out = capsys.readouterr().out
  assert not (tmp_path / "scratch").exists()  # nothing trained
  for name, label in (("bc", "BC"), ("dagger", "DAgger")):
    scores = np.asarray(read_json(task_dir / name / "eval.json")["normalized_scores"])
    line = next(l for l in out.splitlines() if l.startswith(f"| {TASK} | {label} |"))
    assert f"{scores.mean():.2f} ± {scores.std():.2f}" in line
  with pytest.raises(FileNotFoundError, match="hopper/run.json: not found"):
    script.main(script.Args(tasks=(TASK, "hopper"), from_results=args.results, save=False))

