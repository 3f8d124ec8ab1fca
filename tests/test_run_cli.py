"""experiments/run.py's bad inputs: one clear line, exit 2, nothing written or lost."""

from pathlib import Path

import pytest
import tyro

from cgail_jax.host import cli, records, runner, rundir
from cgail_jax.host.config import RunConfig
from cgail_jax.host.settings import resolve

ROOT = Path(__file__).resolve().parent.parent
HOPPER_DEMOS = ROOT / "data" / "demos" / "hopper.npz"


def run_guarded(capsys, **kwargs):
  code = cli.guarded(lambda: runner.run(RunConfig(**kwargs)))
  err = capsys.readouterr().err.strip().splitlines()
  return code, err[-1] if err else ""


def snapshot(path: Path):
  return sorted((p.relative_to(path), p.stat().st_size) for p in path.rglob("*"))


@pytest.mark.parametrize("kwargs, message", [
    (dict(env="humanoidx"), "unknown task 'humanoidx'; valid tasks: ant, halfcheetah"),
    (dict(algo="ppo"), "unknown algorithm 'ppo'; valid: gail, cgail, airl, bc, dagger"),
    (dict(k="-1"), "the controller gain must be >= 0"),
    (dict(k="1,x"), "expected numbers separated by commas"),
    (dict(algo="gail", k="1"), "--algo gail is k = 0"),
    (dict(seeds=0), "--seeds must be >= 1"),
    (dict(seed=-1), "--seed must be >= 0"),
    (dict(policy_min_std=0.0), "--policy-min-std must be in (0, 1)"),
    (dict(policy_min_std=0.2, policy_init_std=0.2), "--policy-init-std must be a finite number"),
    (dict(policy_init_std=5e-4), "--policy-init-std must be a number above the std's floor"),
    (dict(algo="bc", fixed_horizon=True), "--fixed-horizon: bc never steps an environment"),
    (dict(algo="dagger", normalize_reward=True), "--normalize-reward: dagger learns no reward"),
    (dict(algo="bc", bc_l2_weight=-1.0), "--bc-l2-weight must be >= 0"),
    (dict(algo="bc", bc_learning_rate=0.0), "--bc-learning-rate must be > 0"),
    (dict(algo="dagger", bc_batch_size=0), "--bc-batch-size must be >= 1"),
])
def test_bad_values_exit_2_with_one_line(capsys, tmp_path, kwargs, message):
  out = tmp_path / "run"
  code, line = run_guarded(capsys, out=out, **kwargs)
  assert code == 2
  assert line.startswith("error: ") and message in line
  assert not out.exists()


def test_missing_demo_file(capsys, tmp_path):
  missing = tmp_path / "nothing.npz"
  code, line = run_guarded(capsys, demos=missing, out=tmp_path / "run")
  assert code == 2 and str(missing) in line
  assert not (tmp_path / "run").exists()


@pytest.mark.skipif(not HOPPER_DEMOS.exists(), reason="shipped hopper demos absent")
def test_demo_file_of_another_task(capsys, tmp_path):
  code, line = run_guarded(capsys, env="walker2d", demos=HOPPER_DEMOS, out=tmp_path / "run")
  assert code == 2 and "hopper" in line and "walker2d" in line
  assert not (tmp_path / "run").exists()


def test_resume_directory_that_is_not_a_run(capsys, tmp_path):
  (tmp_path / "notes.txt").write_text("mine")
  before = snapshot(tmp_path)
  code, line = run_guarded(capsys, resume=tmp_path)
  assert code == 2 and "not a run directory" in line
  assert snapshot(tmp_path) == before


@pytest.mark.skipif(not HOPPER_DEMOS.exists(), reason="shipped hopper demos absent")
def test_existing_run_directory_is_not_overwritten(capsys, tmp_path):
  out = tmp_path / "run"
  out.mkdir()
  (out / "precious.csv").write_text("1,2,3\n")
  code, line = run_guarded(capsys, out=out)
  assert code == 2 and "already exists (pass --force" in line
  assert (out / "precious.csv").read_text() == "1,2,3\n"
  assert [p.name for p in out.iterdir()] == ["precious.csv"]


def test_an_unknown_task_on_the_command_line_is_one_line_and_exit_2(tmp_path, capsys):
  # run.py's own line, in this process (its --help runs as a process in test_faults)
  argv = ["--env", "nope", "--out", str(tmp_path / "r")]
  assert cli.guarded(lambda: runner.run(tyro.cli(RunConfig, args=argv))) == 2
  assert capsys.readouterr().err.strip().splitlines()[-1].startswith(
      "error: unknown task 'nope'")
  assert not (tmp_path / "r").exists()


def test_git_commit_from_the_environment_wins(monkeypatch):
  # A tree copied to a GPU machine has no .git or a stale one: the copier names the commit.
  monkeypatch.setenv("CGAIL_GIT_COMMIT", "f" * 40)
  assert cli.git_commit() == "f" * 40
  monkeypatch.delenv("CGAIL_GIT_COMMIT")
  assert cli.git_commit() != "f" * 40


def test_cpu_note_names_the_one_core_workaround_only_where_it_applies(monkeypatch):
  monkeypatch.setattr(rundir.os, "sched_getaffinity", lambda pid: {0, 1})
  note = rundir.accelerator_note()  # the tests run on the CPU
  assert note.startswith("no GPU/TPU visible") and "taskset -c 0" in note
  monkeypatch.setattr(rundir.os, "sched_getaffinity", lambda pid: {0})
  assert "taskset" not in rundir.accelerator_note()


def test_device_description_says_a_matmul_precision_the_user_set():
  import jax
  before = jax.config.jax_default_matmul_precision
  try:
    jax.config.update("jax_default_matmul_precision", None)
    plain = cli.device_description()
    assert "precision" not in plain and plain.endswith("(cpu)")
    jax.config.update("jax_default_matmul_precision", "highest")
    assert cli.device_description() == plain + ", matmul precision highest"
  finally:
    jax.config.update("jax_default_matmul_precision", before)


def test_policy_min_std_reaches_ppo_and_bc_warm_start():
  from cgail_jax.baselines import BCConfig
  ppo = lambda **kw: resolve(RunConfig(**kw)).imitation.ppo
  # the floor is the recipe's (Hopper's 0.2, Ant's 1e-3) unless the flag gives one
  assert ppo(env="ant").policy_min_std == 1e-3
  assert ppo(env="hopper").policy_min_std == 0.2
  assert ppo(env="ant", policy_min_std=0.05).policy_min_std == 0.05
  ppo_cfg = ppo(env="hopper", policy_min_std=0.2)
  assert ppo_cfg.policy_min_std == 0.2
  assert BCConfig.from_ppo(ppo_cfg).policy_min_std == 0.2
  assert ppo_cfg.policy_init_std is None
  ppo_cfg = ppo(env="hopper", policy_min_std=0.2, policy_init_std=0.69)
  assert (ppo_cfg.policy_init_std, BCConfig.from_ppo(ppo_cfg).policy_init_std) == (0.69, 0.69)


def test_bc_and_dagger_keep_the_experts_std_floor_unless_told():
  bc_floor = lambda **kw: resolve(RunConfig(env="hopper", **kw)).bc_policy.policy_min_std
  for algo in ("bc", "dagger"):  # not the imitation recipe's floor, 0.2
    assert bc_floor(algo=algo) == 1e-3
    assert bc_floor(algo=algo, policy_min_std=0.3) == 0.3
  # a GAIL warm start fits the generator's own policy
  assert bc_floor(algo="gail") == 0.2


def test_every_default_recipe_starts_from_a_fresh_policy():
  from cgail_jax import recipes
  for env in recipes.IMITATION:  # the policy's parameters and input statistics its own
    s = resolve(RunConfig(env=env))
    assert s.imitation.init_from_bc == 0 and s.imitation.ppo.normalize_observations, env
    assert records.args_record(s)["recipe"] == "scratch"


def test_a_recipe_penalty_weight_has_its_penalty_built():
  """A traced weight without the static switch would be silently ignored (the penalty is
  only built with the switch), and a switch without a weight costs time for nothing."""
  from cgail_jax import recipes
  for table in (recipes.IMITATION, recipes.WARM_START):
    for env, recipe in table.items():
      assert recipe.adversarial.gradient_penalty == (recipe.hparams.grad_penalty > 0), env


def test_warm_start_and_policy_delay_are_the_recipes_unless_told():
  from cgail_jax import recipes
  for env in ("halfcheetah", "walker2d"):
    recipe = resolve(RunConfig(env=env, recipe="warm")).imitation
    assert recipe == recipes.WARM_START[env] and recipe.init_from_bc == 100_000
    assert not recipe.ppo.normalize_observations  # BC's input statistics kept
    told = resolve(RunConfig(env=env, recipe="warm", init_from_bc=7, policy_delay=3))
    assert (told.imitation.init_from_bc, told.imitation.hparams.ppo.policy_delay) == (7, 3)
    # config.json's args and recipe write the values the run used
    assert {k: records.args_record(told)[k] for k in ("init_from_bc", "policy_delay")} == {
        "init_from_bc": 7, "policy_delay": 3}
    assert records.recipe_record(told)["init_from_bc"] == 7
    warm = resolve(RunConfig(env=env, recipe="warm"))
    assert records.args_record(warm)["init_from_bc"] == 100_000
    # --init-from-bc alone warm-starts the scratch recipe, whose PPO merges its statistics
    alone = resolve(RunConfig(env=env, init_from_bc=7)).imitation
    assert alone.init_from_bc == 7 and alone.ppo.normalize_observations
  # --preset smoke keeps a warm start but makes it tiny; BC fits the demos' statistics
  # whatever PPO's normalize_observations says (PPO then keeps or updates them)
  from cgail_jax.baselines import BCConfig
  for kind, table in (("scratch", recipes.IMITATION), ("warm", recipes.WARM_START)):
    for env in table:
      smoke = resolve(RunConfig(env=env, preset="smoke", recipe=kind)).imitation
      assert smoke.init_from_bc == (recipes.SMOKE_BC_STEPS if kind == "warm" else 0)
      assert BCConfig.from_ppo(table[env].ppo).normalize_observations
  for bad, flag in ((dict(init_from_bc=-1), "--init-from-bc"),
                    (dict(policy_delay=-1), "--policy-delay"),
                    (dict(recipe="warm"), "hopper has no warm-started recipe"),
                    (dict(recipe="warm", env="ant", algo="bc"), "bc has no adversarial")):
    with pytest.raises(ValueError, match=flag):
      resolve(RunConfig(**{"env": "hopper", **bad}))


def old_record(flags: RunConfig, drop_args=(), drop_recipe=()) -> dict:
  """A config.json as an older commit wrote it: without the format, ``drop_args`` and the
  recipe's ``drop_recipe`` (paths of keys), as JSON holds it."""
  import json
  s = resolve(flags)
  config = json.loads(json.dumps({"args": records.args_record(s),
                                  "recipe": records.recipe_record(s)}, default=str))
  for key in drop_args:
    del config["args"][key]
  for path in drop_recipe:
    node = config["recipe"]
    for key in path[:-1]:
      node = node[key]
    del node[path[-1]]
  return config


def test_migrate_reads_a_record_from_before_the_warm_start_settings_as_without_them():
  added = [("hparams", "ppo", "policy_delay"), ("init_from_bc",), ("matmul_precision",),
           ("adversarial", "disc_input")]
  for env, kind, changed in (("hopper", "scratch", []),
                             ("ant", "warm", ["init_from_bc: 0 -> 100000"]),
                             ("halfcheetah", "warm", ["init_from_bc: 0 -> 100000",
                                                      "matmul_precision: None -> 'highest'"])):
    flags = RunConfig(env=env, recipe=kind)
    migrated = records.migrate(old_record(flags, drop_recipe=added))
    assert migrated["format"] == records.FORMAT
    assert records.recipe_changes(resolve(flags), migrated["recipe"]) == changed
  # what a record holds is kept: a recorded recipe the settings added since do not replace
  whole = old_record(RunConfig(env="ant", recipe="warm"))
  assert records.migrate(whole) == {**whole, "format": records.FORMAT}
  assert records.migrate(records.migrate(whole)) == records.migrate(whole)


def test_migrate_reads_a_record_from_before_recipe_kinds_as_the_recipe_that_made_it():
  for env, algo, warm, kind in (("walker2d", "cgail", 100_000, "warm"),
                                ("walker2d", "cgail", 0, "scratch"),
                                ("hopper", "gail", 100_000, "scratch"),
                                ("ant", "bc", 100_000, "scratch")):
    config = old_record(RunConfig(env=env, algo=algo), drop_args=["recipe"])
    config["args"]["init_from_bc"] = warm
    assert records.flags_from(config).recipe == kind, (env, algo, warm)
  config = old_record(RunConfig(env="ant", recipe="warm"))
  config["args"]["init_from_bc"] = 0  # a record that names its recipe keeps it
  assert records.flags_from(config).recipe == "warm"


def test_migrate_refuses_a_record_of_a_newer_format():
  with pytest.raises(rundir.RunError, match=r"format 2, newer than this code's 1: use the "
                     r"commit it names, abc"):
    records.migrate({"format": records.FORMAT + 1, "commit": "abc", "args": {}})


def test_matmul_precision_is_the_recipes_for_the_adversarial_learners_unless_told():
  from cgail_jax import recipes
  assert recipes.WARM_START["halfcheetah"].matmul_precision == "highest"
  for env, algo, want in (("halfcheetah", "gail", "highest"), ("halfcheetah", "airl", "highest"),
                          ("hopper", "cgail", None), ("halfcheetah", "bc", None),
                          ("halfcheetah", "dagger", None)):
    kind = "warm" if env == "halfcheetah" and algo not in ("bc", "dagger") else "scratch"
    s = resolve(RunConfig(env=env, algo=algo, recipe=kind))
    assert s.matmul_precision == want, (env, algo)
    assert records.args_record(s)["matmul_precision"] == want
  told = resolve(RunConfig(env="halfcheetah", recipe="warm", matmul_precision="default"))
  assert told.matmul_precision == "default"
  assert records.recipe_record(told)["matmul_precision"] == "default"
  assert resolve(RunConfig(env="hopper", algo="bc", matmul_precision="high")
                 ).matmul_precision == "high"
  with pytest.raises(ValueError, match=r"--matmul-precision must be one of default, high, "
                     r"highest, got 'tf32'"):
    RunConfig(env="hopper", matmul_precision="tf32").validate()


def test_default_k_follows_the_algorithm():
  # `run.py --algo gail` and `--algo airl` without --k are plain GAIL and plain AIRL
  # (a default of 1 for every algorithm made the first an error, the second controlled AIRL).
  assert RunConfig(algo="cgail").ks() == [1.0]
  for algo in ("gail", "airl", "bc", "dagger"):
    cfg = RunConfig(algo=algo)
    cfg.validate()
    assert cfg.ks() == [0.0], algo
  assert RunConfig(algo="airl", k="0.5,2").ks() == [0.5, 2.0]
