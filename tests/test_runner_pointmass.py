"""run.py's whole path on the CPU probe task: resume equals an uninterrupted run, a BC warm
start (--init-from-bc) starts GAIL at the expert's level, and the commit recorded is the
one the run started with."""

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import orbax.checkpoint as ocp
import pytest
from PIL import Image

from cgail_jax.host import (ahead, cli, build, compile_cache, curves, loop, records, runner,
                            rundir)
from cgail_jax.host.config import RunConfig
from cgail_jax.host.settings import resolve

SMALL = dict(env="pointmass", algo="cgail", k="0,1", num_envs=16, eval_episodes=4)


def final_leaves(path: Path) -> dict:
  _, ckpt = rundir.RunDir(path).latest_checkpoint()
  return ocp.StandardCheckpointer().restore((ckpt / "state" / "leaves").absolute())


@pytest.fixture(scope="module")
def two_chunks(tmp_path_factory):
  """SMALL over 2 chunks, straight (curves.png's draws recorded, redrawn after every
  chunk; its initial state made beside chunk 1's compile, ``ahead``, as on a GPU's host)
  and stopped after its first chunk (``broken``; made before it), with a copy of the
  stopped run left unresumed for the test that edits its recipe before resuming it."""
  tmp = tmp_path_factory.mktemp("two_chunks")
  cfg = dict(SMALL, chunks=2, total_steps=2 * 2 * 320)
  drawn = []
  plot = curves.plot
  with pytest.MonkeyPatch.context() as m:
    m.setattr(curves, "plot", lambda path: drawn.append(
        (plot(path), len(curves.read_columns(path)["env_steps"]))))
    m.setattr(curves, "EVERY_S", 0.0)
    m.setattr(ahead, "worthwhile", lambda: True)
    straight = runner.run(RunConfig(**cfg, out=tmp / "straight"))
  # max_seconds=0 stops after the first chunk, as an interruption would
  broken = runner.run(RunConfig(**cfg, out=tmp / "broken", max_seconds=0.0))
  shutil.copytree(broken, tmp / "unresumed")
  return straight, drawn, broken, tmp / "unresumed"


def test_interrupted_and_resumed_run_equals_uninterrupted(two_chunks):
  straight, _, broken, _ = two_chunks
  assert json.loads((broken / "eval.json").read_text())["chunks_done"] == 1
  assert not (broken / "start.json").exists()  # no warm start: nothing to score before
  resumed = runner.run(RunConfig(resume=broken))
  assert resumed == broken
  a, b = final_leaves(straight), final_leaves(broken)
  assert a.keys() == b.keys()
  for name in a:
    np.testing.assert_array_equal(np.asarray(a[name]), np.asarray(b[name]))
  ra = json.loads((straight / "eval.json").read_text())["runs"]
  rb = json.loads((broken / "eval.json").read_text())["runs"]
  assert [r["return_mean"] for r in ra] == [r["return_mean"] for r in rb]
  with open(broken / "metrics.csv", newline="") as f:
    setup = [row[loop.SETUP] for row in csv.DictReader(f)]
  assert setup[0] and setup[1]  # each session's first row: its own set-up


def test_metrics_split_each_chunks_time_into_training_and_evaluation(two_chunks):
  straight = two_chunks[0]
  with open(straight / "metrics.csv", newline="") as f:
    table = list(csv.DictReader(f))
  assert list(table[0])[-5:] == ["time/wall_s", loop.SETUP, loop.COMPILE, loop.TRAIN, loop.EVAL]
  assert float(table[0][loop.SETUP]) > 0 and table[1][loop.SETUP] == ""  # once a session
  wall = [float(r["time/wall_s"]) for r in table]
  for row, chunk_wall in zip(table, np.diff([0.0, *wall])):
    train, evaluation, compiling = (float(row[c]) for c in (loop.TRAIN, loop.EVAL, loop.COMPILE))
    assert min(train, evaluation, compiling) >= 0
    assert train + evaluation <= chunk_wall + 2e-3  # rounded to ms
  # the first chunk compiles the chunk and evaluation programs; the second, nothing again
  assert float(table[0][loop.COMPILE]) > 0 and float(table[1][loop.COMPILE]) < 0.5


def test_curves_are_redrawn_after_every_chunk_when_the_interval_is_zero(two_chunks):
  # test_curves' other interval (one draw, at the end) runs this configuration too
  straight, drawn, _, _ = two_chunks
  assert drawn == [(straight / "curves.png", rows) for rows in (1, 2)]
  with Image.open(straight / "curves.png") as im:
    # the score twice, D, and the five diagnostics (curves.DIAGNOSTICS), three a row
    assert im.format == "PNG" and im.size == (3 * 420, 3 * 340)


def test_a_resume_under_changed_recipes_is_refused_naming_what_changed(two_chunks):
  cfg = resolve(RunConfig(**SMALL))
  recorded = json.loads(json.dumps(records.recipe_record(cfg)))  # as config.json holds it
  assert records.recipe_changes(cfg, recorded) == []
  lr, epochs = recorded["hparams"]["ppo"]["learning_rate"], recorded["ppo"]["num_epochs"]
  recorded["ppo"]["num_epochs"] += 1
  recorded["hparams"]["ppo"]["learning_rate"] = 0.5
  assert records.recipe_changes(cfg, recorded) == [
      f"hparams.ppo.learning_rate: 0.5 -> {lr!r}", f"ppo.num_epochs: {epochs + 1} -> {epochs}"]
  # the run directory's recipe edited, as a later commit's recipes would differ
  out = two_chunks[3]
  config = json.loads((out / "config.json").read_text())
  config["recipe"]["ppo"]["num_epochs"] += 1
  (out / "config.json").write_text(json.dumps(config))
  with pytest.raises(rundir.RunError, match=r"the imitation recipe changed since this run "
                     r"started \(ppo\.num_epochs: \d+ -> \d+\); resume it at its commit"):
    runner.run(RunConfig(resume=out))


def test_bc_warm_start_starts_near_the_expert(tmp_path):
  cfg = dict(SMALL, k="1", chunks=1, total_steps=320)
  warm = runner.run(RunConfig(**cfg, init_from_bc=500, out=tmp_path / "warm"))
  score = lambda p: json.loads((p / "eval.json").read_text())["runs"][0]["normalized_score"]
  # one GAIL iteration from a fresh policy scores about 0 (-0.14 when measured); from BC:
  assert score(warm) > 0.9, score(warm)
  start = json.loads((warm / "start.json").read_text())  # the BC policy, before any step
  assert [r["run"] for r in start["runs"]] == ["k=1,seed=0"]
  assert start["runs"][0]["normalized_score"] > 0.9 and start["eval_episodes"] == 4


def test_a_run_traces_under_its_matmul_precision_and_leaves_jax_as_it_was(tmp_path,
                                                                          monkeypatch):
  import jax
  before = jax.config.jax_default_matmul_precision
  seen = []
  program = runner.chunk_program
  monkeypatch.setattr(runner, "chunk_program", lambda *a: (
      seen.append(jax.config.jax_default_matmul_precision), program(*a))[1])
  path = runner.run(RunConfig(env="pointmass", algo="bc", total_steps=20, chunks=1,
                              eval_episodes=2, matmul_precision="highest", out=tmp_path / "bc"))
  assert seen == ["highest"] and jax.config.jax_default_matmul_precision == before
  config = json.loads((path / "config.json").read_text())
  assert config["args"]["matmul_precision"] == "highest"
  for record in (config, json.loads((path / "eval.json").read_text())):
    assert record["device"].endswith(", matmul precision highest")


def test_run_records_the_commit_it_started_with(tmp_path, monkeypatch):
  # A run of hours outlives commits to its checkout: eval.json, written at the end, must
  # name the code that trained, as config.json does, not the checkout's HEAD by then.
  heads = iter(["started-here", "moved-on"])
  monkeypatch.setattr(cli, "git_commit", lambda: next(heads, "moved-on-again"))
  path = runner.run(RunConfig(env="pointmass", algo="bc", total_steps=100, chunks=1,
                              eval_episodes=2, out=tmp_path / "bc"))
  config = json.loads((path / "config.json").read_text())
  evaluation = json.loads((path / "eval.json").read_text())
  assert config["commit"] == evaluation["commit"] == "started-here"


def test_chunk_return_is_weighted_by_episodes():
  # steps of a chunk: per-step mean episode return (0 where none ended) and episode counts
  metrics = {"env/episode_return": np.array([0.0, 10.0, 0.0, 40.0]),
             "env/episodes": np.array([0.0, 1.0, 0.0, 3.0]), "x": np.array([1.0, 3.0])}
  row = rundir.host_scalars(metrics)
  assert row["env/episode_return"] == pytest.approx((10.0 + 3 * 40.0) / 4)  # not 12.5
  assert row["env/episodes"] == pytest.approx(1.0) and row["x"] == pytest.approx(2.0)
  none = rundir.host_scalars({"env/episode_return": np.zeros(3), "env/episodes": np.zeros(3)})
  assert np.isnan(none["env/episode_return"])


def test_bc_regularisation_flags_reach_bc_and_dagger():
  from cgail_jax import envs
  from cgail_jax.data import demos
  raw = envs.make("pointmass")
  expert = demos.load("pointmass").replace(meta={})
  for algo in ("bc", "dagger"):
    cfg = RunConfig(env="pointmass", algo=algo, bc_entropy_weight=0.25, bc_l2_weight=0.5,
                    bc_learning_rate=2e-3, preset="smoke")
    hp = build.build(resolve(cfg), raw, expert).hparams(0.0)
    bc_hp = hp if algo == "bc" else hp.bc
    assert (bc_hp.learning_rate, bc_hp.entropy_weight, bc_hp.l2_weight) == (2e-3, 0.25, 0.5)


def test_bc_settings_default_per_task_and_flags_win():
  lr_batch = lambda **kw: (lambda r: (r.learning_rate, r.batch_size))(
      resolve(RunConfig(**kw)).bc)
  assert lr_batch(env="hopper") == (1e-3, 256)
  assert lr_batch(env="halfcheetah") == (8.1e-3, 64)
  assert lr_batch(env="halfcheetah", bc_learning_rate=1e-3) == (1e-3, 64)
  assert lr_batch(env="halfcheetah", bc_batch_size=256) == (8.1e-3, 256)
  record = records.args_record(resolve(RunConfig(env="halfcheetah", algo="bc")))
  assert (record["bc_learning_rate"], record["bc_batch_size"]) == (8.1e-3, 64)
  from cgail_jax import envs
  from cgail_jax.data import demos
  cfg = RunConfig(env="pointmass", algo="bc", preset="smoke")  # the default entry reaches BC
  alg = build.build(resolve(cfg), envs.make("pointmass"),
                    demos.load("pointmass").replace(meta={}))
  assert alg.hparams(0.0).learning_rate == 1e-3


def test_dagger_buffer_keeps_the_demonstrations_over_more_rounds_than_the_recipe():
  # the buffer is sized from the run's rounds; a capacity for the recipe's 20 would wrap
  # in round 21 and overwrite the demonstrations
  import jax
  from cgail_jax import envs
  from cgail_jax.data import demos
  expert = demos.load("pointmass").replace(meta={})
  raw = envs.make("pointmass")
  probe = build.build(resolve(RunConfig(env="pointmass", algo="dagger", preset="smoke")), raw,
                      expert)
  rounds = 25
  cfg = RunConfig(env="pointmass", algo="dagger", preset="smoke", chunks=1,
                  total_steps=rounds * probe.steps_per_step)
  alg = build.build(resolve(cfg), raw, expert)
  hp = alg.hparams(0.0).as_arrays()
  state = alg.init(jax.random.PRNGKey(0), expert)
  step = jax.jit(lambda s, k: alg.step(hp, s, k, expert))
  for key in jax.random.split(jax.random.PRNGKey(1), rounds):
    state, _ = step(state, key)
  n = expert.num_transitions
  assert int(state.buffer.size) == n + rounds * alg.steps_per_step
  np.testing.assert_array_equal(np.asarray(state.buffer.obs[:n]), np.asarray(expert.obs))


def test_a_chunk_hands_the_state_back_laid_out_and_typed_as_it_took_it():
  # a state that comes back otherwise makes the next chunk compile the program again; the
  # state made beside chunk 1's compile (ahead.py) is laid out as its shapes said
  import jax
  from cgail_jax import envs
  from cgail_jax.data import demos
  cfg = RunConfig(env="pointmass", algo="cgail", k="0,10", preset="smoke")
  expert = demos.load("pointmass").replace(meta={})
  alg = build.build(resolve(cfg), envs.make("pointmass"), expert)
  sweep = runner.place_sweep(alg, [alg.hparams(k) for k in (0.0, 10.0)], [0, 1], expert, 1,
                             ahead_of_chunk=True)
  chunk = runner.chunk_program(alg, 1, sweep)
  keys = jax.vmap(jax.random.split)(sweep.keys)[:, 1]
  chunk.lower(sweep.hparams, sweep.state.abstract, keys, sweep.expert_data).compile()
  placed = sweep.state.result()
  compiled = []
  listen = lambda event, *_, **__: compiled.append(event.endswith("backend_compile_duration"))
  jax.monitoring.register_event_duration_secs_listener(listen)
  try:
    state, _ = chunk(sweep.hparams, placed, keys, sweep.expert_data)
  finally:
    jax.monitoring.unregister_event_duration_listener(listen)
  assert not any(compiled)  # chunk 1 ran the program compiled for the shapes
  typed = lambda x: (x.sharding, x.shape, x.dtype, x.weak_type)
  went_in, came_back, said = (jax.tree.leaves(jax.tree.map(typed, t))
                              for t in (placed, state, sweep.state.abstract))
  assert went_in == came_back == said
  chunk(sweep.hparams, state, keys, sweep.expert_data)
  assert chunk._cache_size() == 1  # the second chunk ran the first one's program


def test_a_chunk_hands_back_strong_types_where_its_step_makes_weak_ones():
  # brax's tasks step to weakly typed floats (done); handed on, the next chunk compiles again
  import jax
  import jax.numpy as jnp
  from cgail_jax.step import scan_steps
  step = lambda h, s, k: ({"done": jnp.where(s["done"] > h, 0.0, 1.0), "n": s["n"] + 1}, {})
  chunk = jax.jit(scan_steps(step, 2))
  state = {"done": jnp.zeros(3), "n": jnp.zeros((), jnp.int32)}
  out, _ = chunk(0.5, state, jax.random.PRNGKey(0))
  assert jax.tree.map(jax.typeof, out) == jax.tree.map(jax.typeof, state)
  chunk(0.5, out, jax.random.PRNGKey(1))
  assert chunk._cache_size() == 1


CACHE_OPTIONS = ("jax_compilation_cache_dir", "jax_enable_compilation_cache",
                 "jax_persistent_cache_min_compile_time_secs",
                 "jax_persistent_cache_min_entry_size_bytes")


@pytest.fixture
def jax_cache_options():
  """The session's cache settings (conftest's), put back after a test that changes them."""
  import jax
  from jax.experimental.compilation_cache import compilation_cache
  saved = {name: getattr(jax.config, name) for name in CACHE_OPTIONS}
  yield
  for name, value in saved.items():
    jax.config.update(name, value)
  compilation_cache.reset_cache()


def test_compiled_programs_go_to_the_cache_folder_unless_turned_off(tmp_path, monkeypatch,
                                                                    jax_cache_options):
  import jax
  monkeypatch.delenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", raising=False)  # conftest's
  monkeypatch.setenv(compile_cache.ENV_DIR, str(tmp_path / "on"))
  cfg = cli.parse(RunConfig, args=["--env", "pointmass", "--algo", "bc", "--total-steps", "20",
                                   "--chunks", "1", "--eval-episodes", "2", "--out",
                                   str(tmp_path / "run")])
  runner.run(cfg)
  assert any((tmp_path / "on").glob("jit_*"))
  # off: a program compiled afresh (a new function) is written to neither folder
  written = set((tmp_path / "on").iterdir())
  monkeypatch.setenv(compile_cache.ENV_DIR, str(tmp_path / "off"))
  cli.parse(RunConfig, args=["--no-compile-cache"])
  jax.jit(lambda x: x * 3 + 1)(np.arange(5.0)).block_until_ready()
  assert set((tmp_path / "on").iterdir()) == written and not (tmp_path / "off").exists()
