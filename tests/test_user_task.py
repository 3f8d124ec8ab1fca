"""A user's own MJX task named by ``module:factory`` (``tests/user_env.py``): its spec is read
from the env, its recipes are the closest built-in task's (and say so), and every command
runs on it end to end: expert training, demos, C-GAIL (``--preset smoke``) and render. Bad
names and factories are one line and exit 2."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cgail_jax import envs, recipes
from cgail_jax.data import demos, experts
from cgail_jax.host import cli, records, runner
from cgail_jax.host.config import RunConfig
from cgail_jax.host.settings import resolve
from test_train_expert import ROOT, load_script

TASK = "tests.user_env:make"


def test_spec_is_read_from_the_env_and_recipes_follow_the_rule():
  spec = envs.task_spec(TASK)
  assert (spec.observation_size, spec.action_size, spec.episode_length) == (2, 1, 50)
  assert (spec.builtin, spec.mjx, spec.terminates, spec.never_terminates) == (
      False, True, True, False)  # termination left unsaid: it may terminate
  assert envs.recipe_task(TASK) == "hopper"
  assert envs.recipe_task("tests.user_env:make_never_terminating") == "halfcheetah"
  assert envs.recipe_task("tests.user_env:make_walker_like") == "walker2d"
  assert envs.task_spec("tests.user_env:make_never_terminating").never_terminates
  assert resolve(RunConfig(env=TASK)).imitation == recipes.IMITATION["hopper"]
  swimmer = resolve(RunConfig(env=TASK, recipe_from="swimmer"))
  assert (swimmer.imitation, swimmer.bc) == (recipes.IMITATION["swimmer"], recipes.BC["swimmer"])
  assert envs.recipe_origin(TASK, "ant") == ("ant", "--recipe-from")
  # its files never take a shipped task's name
  assert envs.file_name(TASK) == "tests.user_env__make"
  assert demos.demo_path(TASK).name == "tests.user_env__make.npz"
  assert experts.default_dir(TASK).name == "tests.user_env__make"
  assert envs.file_name("hopper") == "hopper" and envs.recipe_task("hopper") == "hopper"


def test_an_env_asks_for_staggered_starts_and_the_flag_overrides_it():
  staggered = "tests.user_env:make_staggered"
  assert envs.task_spec(staggered).staggered_starts and not envs.task_spec(TASK).staggered_starts
  recipe = lambda **kw: resolve(RunConfig(**kw)).imitation
  on = recipe(env=staggered)
  assert on == dataclasses.replace(recipes.IMITATION["halfcheetah"], ppo=dataclasses.replace(
      recipes.IMITATION["halfcheetah"].ppo, staggered_starts=True))
  assert recipe(env=staggered, staggered_starts=False) == recipes.IMITATION["halfcheetah"]
  assert recipe(env="hopper", staggered_starts=True).ppo == (
      dataclasses.replace(recipes.IMITATION["hopper"].ppo, staggered_starts=True))
  # the record says what ran: a resume reads it back, whatever the env says by then
  args = lambda env: records.args_record(resolve(RunConfig(env=env)))
  assert args(staggered)["staggered_starts"] is True
  assert args(TASK)["staggered_starts"] is False
  old = args(staggered)
  del old["staggered_starts"]  # a record from before the setting: its envs started together
  assert records.flags_from({"args": old}).staggered_starts is False


@pytest.mark.parametrize("name, message", [
    ("nope", "unknown task 'nope'; valid tasks: ant, halfcheetah, hopper, pointmass, "
             "swimmer, walker2d (built in), playground:<Name>"),
    ("no_such_module:make", "no_such_module:make: cannot import 'no_such_module' "
                            "(ModuleNotFoundError"),
    ("tests.user_env:nothing", "tests.user_env:nothing: tests.user_env has no callable "
                               "'nothing'"),
    ("tests.user_env:make_raising", "tests.user_env:make_raising: the factory raised "
                                    "RuntimeError: no licence for this simulator"),
    ("tests.user_env:make_not_an_env", "the factory returned dict, which has no reset or "
                                       "step: a brax-style env is needed"),
    ("tests.user_env:make_dict_observations", "observation_size must be an int >= 1, got "
                                              "{'state': (2,)}"),
    ("tests.user_env:make_staggered_maybe", "tests.user_env:make_staggered_maybe: "
                                            "staggered_starts must be True or False, got 'yes'"),
    ("hopper --recipe-from ant", "--recipe-from ant: hopper is built in and trains with its "
                                 "own recipes"),
    (TASK + " --recipe-from humanoid", "--recipe-from must be one of ant, halfcheetah, "
                                       "hopper, swimmer, walker2d, pointmass, got 'humanoid'"),
])
def test_bad_names_and_factories_are_one_line_and_exit_2(tmp_path, capsys, name, message):
  name, _, recipe_from = name.partition(" --recipe-from ")
  code = cli.guarded(lambda: runner.run(RunConfig(env=name, recipe_from=recipe_from or None,
                                                  out=tmp_path / "run")))
  err = capsys.readouterr().err.strip().splitlines()
  assert code == cli.EXIT_USAGE and len(err) == 1, err
  assert err[0].startswith("error: ") and message in err[0], err
  assert not (tmp_path / "run").exists()


def test_expert_demos_cgail_and_render_end_to_end(tmp_path, capsys):
  train_expert, make_demos = load_script(), load_script("experiments/make_demos.py",
                                                        "make_demos")
  expert_dir, npz = tmp_path / "expert", tmp_path / "demos" / "mine.npz"
  args = train_expert.Args(env=TASK, num_envs=8, total_steps=2 * 640, chunks=1,
                           eval_episodes=4, out=tmp_path / "expert_run",
                           save_expert=expert_dir)
  assert cli.guarded(lambda: train_expert.main(args)) == 0
  assert "not a built-in task; its recipes are hopper's (the rule: it may terminate)" in (
      capsys.readouterr().err)
  record = json.loads((tmp_path / "expert_run" / "config.json").read_text())
  assert record["recipe_from"] == {"task": "hopper", "why": "the rule: it may terminate"}
  assert json.loads((expert_dir / "expert.json").read_text())["solver_settings"] is None

  demo_args = make_demos.Args(env=TASK, episodes=4, random_episodes=50,
                              expert_dir=expert_dir, out=npz)
  assert cli.guarded(lambda: make_demos.main(demo_args)) == 0
  trajectories, _ = demos.read_trajectories(TASK, npz)
  assert trajectories.obs.shape[1] == 2 and trajectories.acts.shape[1] == 1
  assert trajectories.lengths.max() <= 50  # the task's own time limit
  # made again without --force: refused, the file kept
  before = npz.read_bytes()
  assert cli.guarded(lambda: make_demos.main(demo_args)) == cli.EXIT_USAGE
  assert npz.read_bytes() == before

  path = runner.run(RunConfig(env=TASK, preset="smoke", demos=npz, chunks=1,
                              eval_episodes=4, out=tmp_path / "run"))
  config = json.loads((path / "config.json").read_text())
  assert config["recipe_from"]["task"] == "hopper" and config["solver"] is None
  result = json.loads((path / "eval.json").read_text())["runs"][0]
  assert np.isfinite(result["normalized_score"])

  render_script = load_script("experiments/render.py", "render_script")
  from cgail_jax import render
  try:
    render.check_gl()
  except render.RenderError as e:
    pytest.skip(f"no offscreen OpenGL here: {e}")
  out = tmp_path / "render"
  cfg = render_script.Config(run=path, expert=expert_dir, out=out, mp4=False, width=64,
                             height=48, fps=5.0)
  assert render_script.guarded(cfg) == 0
  assert (out / "rollout.gif").stat().st_size > 0 and (out / "rollout_strip.png").exists()


def test_missing_demos_of_a_new_task_say_how_to_make_them(tmp_path, capsys):
  code = cli.guarded(lambda: runner.run(RunConfig(env=TASK, preset="smoke",
                                                  demos=tmp_path / "none.npz")))
  err = capsys.readouterr().err.strip().splitlines()
  assert code == cli.EXIT_USAGE
  assert err[-1] == (f"error: {tmp_path / 'none.npz'}: no such demo file; make them: "
                     f"experiments/train_expert.py --env {TASK} --save-expert DIR, then "
                     f"experiments/make_demos.py --env {TASK} --expert-dir DIR")


def test_a_factory_in_a_file_and_its_fixed_horizon(tmp_path, capsys):
  # a pure-JAX env (the probe's point mass, which leaves its box when pushed) from a file
  (tmp_path / "my_env.py").write_text(
      "from cgail_jax.envs.probe import PointMass\n\n"
      "def make():\n  env = PointMass(dim=1, max_step=1.0)\n  env.episode_length = 7\n"
      "  return env\n")
  name = f"{tmp_path / 'my_env.py'}:make"
  spec = envs.task_spec(name)
  assert (spec.observation_size, spec.action_size, spec.episode_length, spec.mjx) == (
      1, 1, 7, False)  # no MjModel: nothing to draw
  assert spec.terminates and envs.recipe_task(name) == "hopper"
  push = jnp.ones(1)
  standard, train = envs.make_eval_and_train(name, fixed_horizon=True)
  s, t = standard.reset(jax.random.PRNGKey(0)), train.reset(jax.random.PRNGKey(0))
  dones, flags = [], []
  for _ in range(4):  # out of the box (|x| > 2) by the third push from x in [-1, 1]
    s, t = standard.step(s, push), train.step(t, push)
    dones.append((float(s.done), float(t.done)))
    flags.append(float(t.info[envs.UNHEALTHY]))
  assert dones[-1] == (1.0, 0.0) and all(d == 0.0 for _, d in dones)
  assert flags == [d for d, _ in dones]  # the dropped done, kept as the fall's flag
  np.testing.assert_allclose(t.obs, s.obs)  # the same steps, only done dropped
