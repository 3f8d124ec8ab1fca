"""The paper pipeline's plan and its edges, no training: how reproduce.py lays a task's
methods out as programs and shares a deadline among them, its user errors, the wall time
summed over resumed sessions, merging programs between trees (merge_results.py) and
reproduce_programs.sh's argument checks. tests/test_reproduce.py runs the pipeline."""

import csv
import dataclasses
import importlib.util
import json
import subprocess
import sys

import pytest

from cgail_jax.host import cli, rundir
from paper import reproduce

from conftest import ROOT
from test_reproduce import TASK, bc_dagger_script, read_json, tiny


def test_plan_shares_one_program_for_gail_and_cgail(tmp_path):
  ks = lambda methods: [p.config.k for p in reproduce.plan(tiny(tmp_path, methods=methods))]
  assert ks(reproduce.METHODS) == ["0,0.1,1,10", "0,0.1,1,10", "0", "0", "0"]
  assert ks(("gail",)) == ["0"] and ks(("cgail",)) == ["0.1,1,10"]
  assert ks(("gail_warm",)) == ["0"] and ks(("cgail_warm", "bc")) == ["0.1,1,10", "0"]
  # a program's run directory named apart from --runs-dir (e.g. a committed run)
  named = reproduce.plan(tiny(tmp_path, methods=("gail", "bc"), run_dirs=("cgail=x/y",)))
  assert [str(p.config.out) for p in named] == ["x/y", str(tmp_path / "runs" / "bc")]
  # the warm-started rows at one k picked beforehand: one program of GAIL and that k
  warm = reproduce.plan(tiny(tmp_path, methods=("gail_warm", "cgail_warm"), warm_ks=(10.0,)))
  assert [p.config.k for p in warm] == ["0,10"]
  assert [m.name for m in warm[0].methods] == ["cgail_warm_k10", "gail_warm"]


@pytest.mark.parametrize("env", ["ant", "halfcheetah", "walker2d", "hopper", "swimmer", TASK])
def test_the_warm_program_is_the_cgail_program_started_from_bc(tmp_path, env):
  from cgail_jax import recipes
  from cgail_jax.host.config import RunConfig
  from cgail_jax.host.settings import resolve
  recipe = lambda flags: resolve(flags).imitation
  args = reproduce.Args(env=env, runs_dir=tmp_path / "runs")
  programs = {p.name: p for p in reproduce.plan(args)}
  scratch, warm = programs["cgail"].config, programs["cgail_warm"].config
  assert [m.name for m in programs["cgail_warm"].methods] == [
      "cgail_warm_k0.1", "cgail_warm_k1", "cgail_warm_k10", "gail_warm"]
  assert (warm.algo, warm.k, warm.seeds, warm.seed) == (scratch.algo, scratch.k, 5, 0)
  assert (warm.chunks, warm.eval_episodes) == (scratch.chunks, scratch.eval_episodes)
  resolved = recipe(warm)
  assert recipe(scratch).init_from_bc == 0
  if env in recipes.WARM_START:  # the task's warm recipe as run.py --recipe warm runs it
    assert warm.recipe == "warm" and resolved == recipe(RunConfig(env=env, recipe="warm"))
  else:  # its own recipe, warm-started with the same BC steps
    assert warm.recipe == "scratch" and resolved == dataclasses.replace(
        recipe(scratch), init_from_bc=recipes.WARM_BC_STEPS)
  assert resolved.init_from_bc == recipes.WARM_BC_STEPS > 0
  args = dataclasses.replace(args, warm_bc_steps=300)
  assert recipe(reproduce.plan(args)[1].config).init_from_bc == 300


def test_policy_min_std_reaches_every_program(tmp_path):
  programs = reproduce.plan(tiny(tmp_path, policy_min_std=0.2))
  assert [p.name for p in programs] == ["cgail", "cgail_warm", "airl", "bc", "dagger"]
  assert [p.config.policy_min_std for p in programs] == [0.2] * 5
  assert {p.config.policy_min_std for p in reproduce.plan(tiny(tmp_path))} == {None}
  programs = reproduce.plan(tiny(tmp_path, policy_min_std=0.2, policy_init_std=0.69))
  assert [p.config.policy_init_std for p in programs] == [0.69] * 5


def test_every_program_of_a_task_runs_at_its_imitation_recipes_matmul_precision(tmp_path,
                                                                               monkeypatch):
  import dataclasses
  from cgail_jax import recipes
  from cgail_jax.host.settings import resolve
  monkeypatch.setitem(recipes.IMITATION, "halfcheetah", dataclasses.replace(
      recipes.IMITATION["halfcheetah"], matmul_precision="highest"))
  assert recipes.IMITATION[TASK].matmul_precision is None
  monkeypatch.setitem(recipes.WARM_START, "halfcheetah", dataclasses.replace(
      recipes.WARM_START["halfcheetah"], matmul_precision="high"))
  for env, want, warm in (("halfcheetah", "highest", "high"), (TASK, None, None)):
    programs = reproduce.plan(tiny(tmp_path, env=env, methods=("cgail", "airl", "bc", "dagger",
                                                               "gail_warm")))
    assert [p.name for p in programs] == ["cgail", "cgail_warm", "airl", "bc", "dagger"]
    # BC's and DAgger's too, which run.py alone leaves at JAX's own setting; the warm
    # program at its own recipe's
    assert [resolve(p.config).matmul_precision for p in programs] == [want, warm] + [want] * 3


def test_deadline_cuts_each_program_to_its_share_of_the_time_left(tmp_path):
  margin, weights = reproduce.DEADLINE_MARGIN_S, reproduce.PROGRAM_WEIGHTS
  limit = lambda name="cgail", pending=("cgail",), **kw: lambda elapsed: (
      reproduce.program_seconds(tiny(tmp_path, **kw), elapsed, name, pending))
  assert limit()(100.0) is None and limit(max_seconds=50.0)(100.0) == 50.0
  deadline = limit(deadline_seconds=500.0)  # the last program: all that is left
  assert deadline(0.0) == 500.0 - margin and deadline(340.0) == 100.0 and deadline(480.0) == 0.0
  assert limit(deadline_seconds=500.0, max_seconds=30.0)(100.0) == 30.0
  # baselines and the warm-started rows first, C-GAIL/GAIL last with what they leave
  names = [p.name for p in reproduce.plan(tiny(tmp_path))]
  order = sorted(names, key=reproduce.RUN_ORDER.index)
  assert order == ["bc", "dagger", "airl", "cgail_warm", "cgail"]
  assert set(weights) == set(reproduce.RUN_ORDER)
  total = sum(weights.values())
  bc = limit("bc", tuple(order), deadline_seconds=500.0)(0.0)
  assert bc == pytest.approx((500.0 - margin) * weights["bc"] / total)
  # 200 s in, AIRL and C-GAIL left: AIRL gets its part of the 240 s
  airl = limit("airl", ("airl", "cgail"), deadline_seconds=500.0)(200.0)
  assert airl == pytest.approx(240.0 * weights["airl"] / (weights["airl"] + weights["cgail"]))
  assert limit("cgail", ("cgail",), deadline_seconds=500.0)(200.0) == pytest.approx(240.0)
  assert limit("bc", tuple(order), deadline_seconds=500.0, max_seconds=10.0)(0.0) == 10.0


@pytest.mark.parametrize("setup, overrides, message", [
    (lambda t: (t / "results" / TASK).mkdir(parents=True), {}, "pass --force"),
    (lambda t: (t / "runs" / "bc").mkdir(parents=True) or (t / "runs" / "bc" / "x").touch(),
     {}, "run directory exists"),
    (lambda t: None, dict(runs_dir=None, results=None), "is inside"),
    (lambda t: None, dict(methods=("gail", "ppo")), "expected distinct names"),
    (lambda t: None, dict(env="humanoidx"), "unknown task 'humanoidx'"),
    (lambda t: None, dict(deadline_seconds=0.0), "--deadline-seconds must be > 0"),
    (lambda t: None, dict(warm_bc_steps=0), "--warm-bc-steps must be >= 1"),
    (lambda t: None, dict(warm_ks=(5.0,)), "--warm-ks 5: expected distinct values among"),
    (lambda t: None, dict(warm_ks=()), "--warm-ks (none): expected"),
    (lambda t: None, dict(run_dirs=("cgail",)), "--run-dirs cgail: expected PROGRAM=DIR"),
    (lambda t: None, dict(run_dirs=("ppo=x",)), "--run-dirs ppo=x: expected PROGRAM=DIR"),
    (lambda t: None, dict(run_dirs=("bc=a", "bc=b")), "--run-dirs bc=a: expected"),
    (lambda t: None, dict(policy_min_std=1.5), "--policy-min-std must be in (0, 1)"),
    (lambda t: None, dict(policy_init_std=5e-4), "--policy-init-std must be a number above"),
])
def test_user_errors_stop_before_running(capsys, tmp_path, setup, overrides, message):
  setup(tmp_path)
  if "results" in overrides:  # --runs-dir inside <results>/<task>
    overrides = dict(results=tmp_path / "results", runs_dir=tmp_path / "results" / TASK / "r")
  before = sorted(tmp_path.rglob("*"))
  code = cli.guarded(lambda: reproduce.reproduce(tiny(tmp_path, **overrides)))
  err = capsys.readouterr().err.strip().splitlines()
  assert code == cli.EXIT_USAGE and len(err) == 1
  assert err[0].startswith("error: ") and message in err[0]
  assert sorted(tmp_path.rglob("*")) == before  # nothing ran, nothing was written


def test_a_run_dir_inside_the_task_tree_is_refused_before_running(capsys, tmp_path):
  inside = f"bc={tmp_path / 'results' / TASK / 'bc_run'}"
  code = cli.guarded(lambda: reproduce.reproduce(tiny(tmp_path, methods=("bc",),
                                                      run_dirs=(inside,))))
  err = capsys.readouterr().err.strip().splitlines()
  assert code == cli.EXIT_USAGE and err == [
      f"error: --run-dirs {inside}: the bc program's run directory is inside "
      f"{tmp_path / 'results' / TASK}, where every folder is read as a method; pick another"]
  assert not (tmp_path / "results").exists()


def test_script_refuses_to_overwrite(tmp_path, capsys):
  import tyro
  (tmp_path / TASK).mkdir()
  (tmp_path / TASK / "reference.json").write_text("{}")
  argv = ["--env", TASK, "--results", str(tmp_path), "--runs-dir", str(tmp_path / "runs")]
  code = cli.guarded(lambda: reproduce.reproduce(tyro.cli(reproduce.Args, args=argv),
                                                 "pytest"))  # experiments/reproduce.py's line
  assert code == cli.EXIT_USAGE
  assert capsys.readouterr().err.strip().splitlines()[-1] == (
      f"error: {tmp_path / TASK}: results exist (pass --force to replace them, or another "
      "--results)")
  assert (tmp_path / TASK / "reference.json").read_text() == "{}"
  assert not (tmp_path / "runs").exists()


def test_cumulative_wall_adds_each_finished_session(tmp_path):
  assert rundir.cumulative_wall([1, 2, 3, 0.5, 1.5]) == [1, 2, 3, 3.5, 4.5]
  assert rundir.cumulative_wall([4, 1, 2, 1]) == [4, 5, 6, 7] and rundir.cumulative_wall([]) == []
  # a run resumed before the loop counted on: curves.csv's wall_s is cumulative all the same
  with open(tmp_path / "metrics.csv", "w", newline="") as f:
    csv.writer(f).writerows([("env_steps", "time/wall_s", "eval/return[k=0,seed=0]"),
                             (10, 5, 1), (20, 9, 2), (30, 3, 3)])
  rows = reproduce.method_curves(reproduce.Method("bc", "bc", 0.0, "BC"), tmp_path, [0])
  assert rows == [(0, 10, 5.0, 1.0), (0, 20, 9.0, 2.0), (0, 30, 12.0, 3.0)]
  # killed after step 20's row, before its checkpoint: step 20 ran again on resume
  with open(tmp_path / "metrics.csv", "w", newline="") as f:
    csv.writer(f).writerows([("env_steps", "time/wall_s", "eval/return[k=0,seed=0]"),
                             (10, 5, 1), (20, 9, 2), (20, 11, 4), (30, 15, 3)])
  rows = reproduce.method_curves(reproduce.Method("bc", "bc", 0.0, "BC"), tmp_path, [0])
  assert rows == [(0, 10, 5.0, 1.0), (0, 20, 11.0, 4.0), (0, 30, 15.0, 3.0)]


def _task_tree(root, name, device, programs, ref=(1.0, 2.0, 30.0, 4.0), task="hopper"):
  """A minimal reproduce tree: reference.json, run.json and one eval.json per method."""
  d = root / name
  d.mkdir(parents=True)
  (d / "reference.json").write_text(json.dumps(dict(zip(reproduce.REFERENCE_KEYS, ref))))
  entries = {}
  for program, methods in programs.items():
    for m in methods:
      (d / m).mkdir()
      (d / m / "eval.json").write_text(json.dumps({"program": program, "from": device}))
    entries[program] = {"methods": list(methods), "run_wall_s": 10.0}
  (d / "run.json").write_text(json.dumps({
      "task": task, "device": device, "date": "2026-12-14", "commit": f"c-{device}",
      "command": f"run on {device}", "args": {"env": device}, "complete": True, "wall_s": 20.0,
      "programs": entries}))
  return d


def test_merge_moves_whole_programs_with_their_provenance(tmp_path):
  into = _task_tree(tmp_path, "a", "h100", {"cgail": ["cgail_k1", "gail"], "bc": ["bc"]})
  source = _task_tree(tmp_path, "b", "h200", {"cgail": ["cgail_k1", "gail"], "bc": ["bc"],
                                              "dagger": ["dagger"]})
  (into / "bc-metrics.csv").write_text("h100\n")
  (source / "dagger-metrics.csv").write_text("h200\n")
  merged = reproduce.merge_programs(into, source, ["dagger"])
  assert sorted(p.name for p in into.iterdir()) == [
      "bc", "bc-metrics.csv", "cgail_k1", "dagger", "dagger-metrics.csv", "gail",
      "reference.json", "run.json"]
  assert (into / "dagger-metrics.csv").read_text() == "h200\n"
  assert read_json(into / "dagger" / "eval.json")["from"] == "h200"
  assert read_json(into / "gail" / "eval.json")["from"] == "h100"
  run = read_json(into / "run.json")
  assert run == merged and run["task"] == "hopper"
  assert {p: e["device"] for p, e in run["programs"].items()} == {
      "cgail": "h100", "bc": "h100", "dagger": "h200"}
  assert run["programs"]["dagger"]["commit"] == "c-h200"
  assert [(s["device"], s["programs"]) for s in run["sources"]] == [
      ("h100", ["cgail", "bc"]), ("h200", ["dagger"])]
  assert run["device_s"] == 30.0 and run["wall_s"] is None and "args" not in run
  assert [s["args"] for s in run["sources"]] == [{"env": "h100"}, {"env": "h200"}]
  assert [s["complete"] for s in run["sources"]] == [True, True]
  assert [s["device_s"] for s in run["sources"]] == [20.0, 10.0]
  # replacing a program needs --force; the old program's method dirs go
  with pytest.raises(FileExistsError, match="already holds program 'bc'"):
    reproduce.merge_programs(into, source, ["bc"])
  reproduce.merge_programs(into, source, ["bc"], force=True)
  run = read_json(into / "run.json")
  assert read_json(into / "bc" / "eval.json")["from"] == "h200"
  assert not (into / "bc-metrics.csv").exists()  # the source's bc had none: not the old one
  assert [(s["device"], s["programs"]) for s in run["sources"]] == [
      ("h100", ["cgail"]), ("h200", ["dagger"]), ("h200", ["bc"])]
  # each job's device seconds: of the programs the tree keeps from it; its own wall time
  assert [(s["device_s"], s["wall_s"]) for s in run["sources"]] == [(10.0, 20.0)] * 3
  assert read_json(source / "run.json")["device"] == "h200"  # the source is left as it was


@pytest.mark.parametrize("make, programs, error, message", [
    (lambda t: _task_tree(t, "b", "x", {"bc": ["bc"]}, task="ant"), ["bc"], ValueError,
     "task 'ant', but"),
    (lambda t: _task_tree(t, "b", "x", {"bc": ["bc"]}, ref=(1.0, 2.0, 31.0, 4.0)), ["bc"],
     ValueError, "differ"),
    (lambda t: _task_tree(t, "b", "x", {"bc": ["bc"]}), ["airl"], ValueError,
     "no program 'airl'"),
    (lambda t: _task_tree(t, "b", "x", {"bc": ["bc"]}), [], ValueError, "one or more"),
    (lambda t: t / "nowhere", ["bc"], FileNotFoundError, "no run.json"),
    (lambda t: reproduce.merge_programs(
        _task_tree(t, "c", "x", {"bc": ["bc"]}), _task_tree(t, "b", "y", {"airl": ["airl"]}),
        ["airl"]) and t / "c", ["bc"], ValueError, "a merged tree"),
])
def test_merge_refuses_what_would_not_compare(tmp_path, make, programs, error, message):
  into = _task_tree(tmp_path, "a", "h100", {"cgail": ["gail"]})
  before = (into / "run.json").read_text()
  with pytest.raises(error, match=message):
    reproduce.merge_programs(into, make(tmp_path), programs)
  assert (into / "run.json").read_text() == before and sorted(
      p.name for p in into.iterdir()) == ["gail", "reference.json", "run.json"]


def test_merge_script_reports_errors_in_one_line(tmp_path, capsys):
  into = _task_tree(tmp_path, "a", "h100", {"bc": ["bc"]})
  source = _task_tree(tmp_path, "b", "h200", {"bc": ["bc"]})
  spec = importlib.util.spec_from_file_location("merge_results",
                                                ROOT / "experiments" / "merge_results.py")
  script = importlib.util.module_from_spec(spec)
  sys.modules[spec.name] = script  # dataclasses look their module up while building Args
  spec.loader.exec_module(script)
  args = script.Args(into=into, source=source, programs=("bc",))
  assert cli.guarded(lambda: script.main(args)) == 2
  assert capsys.readouterr().err == (
      f"error: {into}: already holds program 'bc' (pass --force to replace it)\n")


@pytest.mark.parametrize("argv, message", [
    (["100", "OUT", "ant"], "error: 'ant' is not TASK:METHOD[,METHOD...]"),
    (["100", "OUT", ":airl"], "error: ':airl' is not TASK:METHOD[,METHOD...]"),
    (["100", "OUT", "ant:airl", "ant:airl"], "error: 'ant:airl' given twice"),
    (["0", "OUT", "ant:airl"], "error: SECONDS must be a positive integer, got '0'"),
    (["100", "OUT", "ant:airl", "--", "--results", "x"],
     "error: --results: the specs and OUT set it; drop it from the flags"),
    (["100", "OUT", "ant:airl", "--", "--methods=bc"],
     "error: --methods=bc: the specs and OUT set it; drop it from the flags"),
])
def test_reproduce_programs_refuses_bad_arguments_before_it_starts(tmp_path, argv, message):
  """experiments/paper/reproduce_programs.sh: one error line, exit 2, no OUT folder made."""
  argv = [str(tmp_path / "out") if a == "OUT" else a for a in argv]
  proc = subprocess.run(["bash", str(ROOT / "experiments" / "paper" / "reproduce_programs.sh"), *argv],
                        capture_output=True, text=True, cwd=tmp_path, timeout=30)
  assert proc.returncode == 2
  assert proc.stderr.strip().splitlines() == [message]
  assert not (tmp_path / "out").exists()


def test_a_row_takes_its_runs_hashes_only_where_every_session_recorded_the_same():
  h = {"code_hash": "a", "data_hash": "d", "recipe_hash": "r"}
  assert reproduce.row_hashes({"hashes": h}, {"hashes": h}) == {**h, "hash_notes": {}}
  resumed = reproduce.row_hashes({"hashes": h}, {"hashes": dict(h, code_hash="b")})
  assert resumed == {**h, "code_hash": None, "hash_notes": {
      "code_hash": "the run was resumed under another one: first session a, last b"}}
  absent = dict(h, data_hash=None, hash_notes={"data_hash": "no data/ at /x"})
  assert reproduce.row_hashes({"hashes": absent}, {"hashes": absent}) == {
      **h, "data_hash": None, "hash_notes": {"data_hash": "no data/ at /x"}}
  old = reproduce.row_hashes({}, {"commit": "c"})  # a run from before the hashes: no guess
  assert old == {**dict.fromkeys(reproduce.RUN_HASH_KEYS), "hash_notes": dict.fromkeys(
      reproduce.RUN_HASH_KEYS, "not recorded: the run predates the hashes")}


def test_bc_dagger_table_names_each_programs_device_in_a_merged_tree():
  script = bc_dagger_script()
  run = {"device": "1x A (gpu); 1x NVIDIA H200 (gpu)", "date": "2026-12-13; 2026-12-14",
         "programs": {"bc": {"device": "1x NVIDIA H200 (gpu)", "date": "2026-12-14"},
                      "dagger": {}}}
  bc, dagger = {"program": "bc"}, {"program": "dagger"}
  assert script.program_device(run, run["programs"]["bc"]) == "1x NVIDIA H200 (gpu)"
  assert script.program_device(dict(run, device="2x B (gpu)"), {}) == "2x B (gpu)"
  data = {"hopper": {"run": dict(run, programs=dict(run["programs"], dagger={
      "device": "1x A (gpu)", "date": "2026-12-13"})), "methods": {"bc": bc, "dagger": dagger}}}
  assert script.made_on_of(data) == ("2026-12-14", "A+NVIDIA H200", 1)
