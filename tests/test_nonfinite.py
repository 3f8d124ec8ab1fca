"""A task whose env steps go non-finite, on a schedule it knows (``tests/nonfinite_env.py``):
the guard ends such an episode and resets its env at either horizon, training leaves the
step's values out and counts it, evaluation scores it as a termination, ``--keep best`` and
the demos keep only finite numbers; and the built-in tasks compute what they did before."""

import dataclasses
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
import pytest

import nonfinite_env
from cgail_jax import envs, evaluation, recipes
from cgail_jax.adversarial import finite_steps
from cgail_jax.data import demos, experts
from cgail_jax.envs import nonfinite
from cgail_jax.host import build, cli, expert_run, rundir, runner
from cgail_jax.host.config import RunConfig
from cgail_jax.host.settings import resolve
from cgail_jax.normalization import RunningStats, exact_if_all, masked_mean
from cgail_jax.ppo import PPO, Transition
from test_train_expert import load_script

TASK = "tests.nonfinite_env:make"
PERIOD = nonfinite_env.PERIOD


def strict_json(path):
  """A JSON file's content; NaN or inf anywhere in it fails."""
  def refuse(name):
    raise AssertionError(f"{path}: {name} in the JSON")
  return json.loads(path.read_text(), parse_constant=refuse)


def nonfinite_numbers(tree, where=""):
  """The places in a JSON tree that hold NaN or inf."""
  if isinstance(tree, dict):
    return [p for k, v in tree.items() for p in nonfinite_numbers(v, f"{where}.{k}")]
  if isinstance(tree, list):
    return [p for i, v in enumerate(tree) for p in nonfinite_numbers(v, f"{where}[{i}]")]
  return [where] if isinstance(tree, float) and not math.isfinite(tree) else []


def test_the_guard_ends_an_episode_at_either_horizon_and_passes_finite_steps_on():
  standard, fixed = envs.make_eval_and_train("tests.nonfinite_env:make_terminating",
                                             fixed_horizon=True)
  assert isinstance(fixed.env, envs.external.NoTermination)  # the guard is outside it
  bare = envs.make("tests.nonfinite_env:make_terminating", guard=False)
  push = jnp.full(2, 0.5)
  states = [env.reset(jax.random.PRNGKey(0)) for env in (standard, fixed, bare)]
  for t in range(1, PERIOD + 1):
    before = states
    states = [env.step(s, push) for env, s in zip((standard, fixed, bare), states)]
    if t < PERIOD:  # finite: the guard hands the step on as it is
      for s in states[:2]:
        np.testing.assert_array_equal(s.obs, states[2].obs)
        assert float(s.reward) == float(states[2].reward) and float(s.info["nonfinite"]) == 0
  assert np.isnan(states[2].obs).all() and float(states[2].done) == 0  # unguarded: NaN on
  for s, b in zip(states[:2], before[:2]):  # ends there, the step before's state in place
    assert (float(s.done), float(s.reward), float(s.info["nonfinite"])) == (1.0, 0.0, 1.0)
    np.testing.assert_array_equal(s.obs, b.obs)
    np.testing.assert_array_equal(s.pipeline_state["x"], b.pipeline_state["x"])


def test_masked_means_and_rows_leave_the_masked_entries_out():
  x = jnp.asarray([1.0, 2.0, 40.0, 3.0])
  keep = jnp.asarray([True, True, False, True])
  assert float(masked_mean(x, keep)) == 2.0 and float(masked_mean(x, ~(keep | True))) == 0.0
  every = jnp.ones(4, bool)
  assert float(masked_mean(x, every)) == float(jnp.mean(x))  # bit for bit
  grad = jax.grad(lambda v: masked_mean(v * v, keep))(x)
  np.testing.assert_allclose(grad, [2 / 3, 4 / 3, 0.0, 2.0])
  assert float(exact_if_all(keep, 1.0, 2.0)) == 2.0
  flat = Transition(obs=x[:, None], raw_action=None, action=x[:, None], log_prob=None,
                    reward=x, next_obs=x[:, None], termination=x * 0, truncation=x * 0,
                    nonfinite=(~keep).astype(jnp.float32))
  seen = finite_steps(flat)
  assert 40.0 not in np.asarray(seen.reward) and float(seen.nonfinite.max()) == 0.0
  assert finite_steps(flat._replace(nonfinite=x * 0)).reward.tolist() == x.tolist()


@pytest.fixture(scope="module")
def rollout():
  """A PPO rollout of 2 training envs, 3 x 7 steps each: every seventh step goes NaN."""
  raw = envs.make(TASK)
  config = recipes.EXPERT["pointmass"].config
  config = dataclasses.replace(config, num_envs=2, unroll_length=7, num_unrolls=3,
                               num_minibatches=2)
  ppo = PPO.create(config, envs.wrap_for_training(raw, nonfinite_env.EPISODE_LENGTH), 2)
  state = ppo.init(jax.random.PRNGKey(0), 2)
  state, traj, stats = jax.jit(ppo.collect)(state, jax.random.PRNGKey(1))
  return ppo, state, traj, stats


def test_a_rollout_ends_the_episode_at_a_nonfinite_step_without_a_termination(rollout):
  _, _, traj, stats = rollout
  bad = np.asarray(traj.nonfinite)  # [U, T, B]: steps 7, 14 and 21 of every env
  assert bad.shape == (3, 7, 2) and (bad[:, -1] == 1).all() and bad[:, :-1].sum() == 0
  assert float(traj.termination.sum()) == 0 and float(traj.truncation.sum()) == 0
  assert np.isfinite(np.asarray(traj.next_obs)).all() and np.isfinite(traj.reward).all()
  assert (float(stats.nonfinite), float(stats.count)) == (6.0, 0.0)  # none ended an episode


def test_the_placeholders_of_a_nonfinite_step_change_nothing_learned(rollout):
  ppo, state, traj, _ = rollout
  hp = recipes.EXPERT["pointmass"].hparams.as_arrays()
  bad = traj.nonfinite[..., None] > 0.5
  other = traj._replace(next_obs=jnp.where(bad, 1e3, traj.next_obs),
                        reward=jnp.where(bad[..., 0], -1e3, traj.reward))
  learn = jax.jit(ppo.learn)
  (a, ma), (b, mb) = (learn(hp, state, t, t.reward, jax.random.PRNGKey(2))
                      for t in (traj, other))
  for x, y in zip(jax.tree.leaves((a.params, ma)), jax.tree.leaves((b.params, mb))):
    np.testing.assert_array_equal(x, y)
  adv, targets = ppo.advantages(state.params, state.obs_stats, traj, traj.reward,
                                hp.replace(reward_scale=1.0))
  assert float(jnp.abs(jnp.where(bad[..., 0], adv, 0.0)).max()) == 0.0  # no advantage there


def test_evaluation_scores_a_nonfinite_step_as_a_termination_and_counts_it():
  env = envs.make(TASK)
  out = jax.device_get(jax.jit(lambda k: evaluation.rollout_episodes(
      env, lambda o, k: jnp.zeros((o.shape[0], 2)), k, 16, nonfinite_env.EPISODE_LENGTH))(
          jax.random.PRNGKey(0)))
  unlucky = out["obs"][:, 0, 0] > 0  # the episodes that meet one (nonfinite_env's rule)
  assert 0 < unlucky.sum() < 16 and (out["nonfinite"] == unlucky).all()
  assert (out["terminated"] == unlucky).all() and np.isfinite(out["obs"]).all()
  assert (out["length"] == np.where(unlucky, PERIOD, nonfinite_env.EPISODE_LENGTH)).all()
  x = out["obs"][:, 0]  # a zero action: the reward is 1 - |x0|^2 each step, 0 at the NaN one
  expected = np.where(unlucky, PERIOD - 1, nonfinite_env.EPISODE_LENGTH) * (1 - (x * x).sum(1))
  np.testing.assert_allclose(out["return"], expected, rtol=1e-5)


def test_keep_best_never_selects_a_chunk_whose_score_is_not_finite():
  chunks = lambda *scores: [{"chunk": i + 1, "chunk_eval": expert_run._finite(s)}
                            for i, s in enumerate(scores)]

  def best(*scores):
    kept = None
    for candidate in chunks(*scores):
      kept = expert_run.better(kept, candidate)
    return None if kept is None else kept["chunk"]

  assert best(math.nan, 2.0, 1.0) == 2  # the case: NaN first, then a finite one
  assert best(1.0, math.nan, 0.5, math.inf) == 1
  assert best(math.nan, -math.inf) is None


def fake_expert(task, directory):
  """An untrained expert of the pointmass recipe's policy: enough to roll out demos."""
  config = recipes.EXPERT["pointmass"].config
  ac = PPO.create(config, None, 2).actor_critic
  params = ac.init(jax.random.PRNGKey(0), 2)
  experts.save(directory, task, config, params["policy"], RunningStats.create(2),
               {"eval_return_mean": math.nan, "solver_settings": None})


def test_make_demos_refuses_when_too_few_whole_episodes_are_finite(tmp_path, capsys):
  task = "tests.nonfinite_env:make_always"
  make_demos = load_script("experiments/make_demos.py", "make_demos")
  fake_expert(task, tmp_path / "expert")
  args = make_demos.Args(env=task, episodes=3, random_episodes=50,
                         expert_dir=tmp_path / "expert", out=tmp_path / "demos.npz")
  assert cli.guarded(lambda: make_demos.main(args)) == cli.EXIT_USAGE
  err = capsys.readouterr().err.strip().splitlines()
  assert err == [f"error: {task}: only 0 of 12 expert episodes met no non-finite step (NaN "
                 "or inf), --episodes asks for 3; no demo file written"]
  assert not any(tmp_path.glob("demos.*"))


def checkpoint_leaves(run_dir):
  """Every array of a run's last checkpoint (read without a template)."""
  _, path = rundir.RunDir(run_dir).latest_checkpoint()
  return jax.tree.leaves(ocp.StandardCheckpointer().restore(path / "state" / "leaves"))


def assert_counts_follow_the_schedule(run_dir, num_envs, steps_per_chunk):
  counts = rundir.read_metrics(run_dir)[nonfinite.METRIC]
  per_env = [c * steps_per_chunk for c in range(len(counts) + 1)]
  assert counts == [nonfinite_env.nonfinite_steps(num_envs, a, b)
                    for a, b in zip(per_env, per_env[1:])]
  return counts


def test_expert_demos_and_run_end_to_end(tmp_path, capsys):
  train_expert = load_script()
  make_demos = load_script("experiments/make_demos.py", "make_demos")
  expert_dir, npz = tmp_path / "expert", tmp_path / "demos.npz"
  # pointmass's expert recipe: 20 steps of every env per iteration, 2 iterations a chunk
  args = train_expert.Args(env=TASK, num_envs=8, total_steps=4 * 160, chunks=2,
                           eval_episodes=8, out=tmp_path / "expert_run",
                           save_expert=expert_dir)
  assert cli.guarded(lambda: train_expert.main(args)) == 0
  counts = assert_counts_follow_the_schedule(tmp_path / "expert_run", 8, 40)
  assert counts == [40, 48]
  err = capsys.readouterr().err
  for chunk, count in enumerate(counts, 1):
    assert (f"warning: {TASK}: {count:.0f} env steps of chunk {chunk} (to env step "
            f"{chunk * 320}) were not finite") in err
  info = strict_json(expert_dir / "expert.json")
  assert info["nonfinite_resets"] == 88 and 0 < info["eval_nonfinite_episodes"] < 8
  strict_json(tmp_path / "expert_run" / "eval.json")
  assert all(np.isfinite(x).all() for x in checkpoint_leaves(tmp_path / "expert_run"))

  demo_args = make_demos.Args(env=TASK, episodes=6, random_episodes=50,
                              expert_dir=expert_dir, out=npz)
  assert cli.guarded(lambda: make_demos.main(demo_args)) == 0
  assert "expert and" in capsys.readouterr().err  # it says how many it dropped
  trajectories, _ = demos.read_trajectories(TASK, npz)
  side = strict_json(demos.sidecar_path(npz))
  dropped = side["nonfinite_episodes_dropped"]
  assert dropped["expert"] > 0 and dropped["random"] > 0
  assert (trajectories.lengths == nonfinite_env.EPISODE_LENGTH).all()  # whole episodes only
  assert side["num_trajectories"] == 6 and side["num_random_episodes"] == 50

  path = runner.run(RunConfig(env=TASK, preset="smoke", demos=npz, chunks=2, eval_episodes=8,
                              out=tmp_path / "run"))
  assert assert_counts_follow_the_schedule(path, 8, 10) == [8, 8]  # smoke: 10 steps a chunk
  result = strict_json(path / "eval.json")
  assert result["nonfinite_resets"] == 16 and 0 < result["runs"][0]["nonfinite_episodes"] < 8
  assert all(np.isfinite(x).all() for x in checkpoint_leaves(path))
  # every JSON written: finite but for config.json's max_grad_norm, inf: the recipes' "no
  # clipping", a setting, not a number the env gave
  written = sorted(tmp_path.rglob("*.json"))
  assert len(written) >= 7
  for name in written:
    places = nonfinite_numbers(json.loads(name.read_text()))
    assert all(name.name == "config.json" and p.endswith(".max_grad_norm") for p in places), (
        name, places)


def test_the_guard_changes_nothing_on_a_task_whose_steps_are_all_finite():
  # AIRL on pointmass (fixed horizon, normalised rewards, next_obs): with the guard and its
  # masks as without them (the code before the guard). Bit for bit under XLA's default
  # flags (a built-in task's metrics.csv is unchanged but for the count's column: checked
  # by hand on hopper's and pointmass's smoke runs); these tests compile with cheaper flags,
  # under which the guard's selects change how XLA fuses, and so the last bits.
  cfg = resolve(RunConfig(env="pointmass", preset="smoke", algo="airl"))
  expert = demos.load("pointmass").replace(meta={})
  runs = []
  for guard in (False, True):
    _, train_env = envs.make_eval_and_train("pointmass", cfg.fixed_horizon, guard)
    alg = build.build(cfg, train_env, expert)
    sweep = runner.place_sweep(alg, [alg.hparams(1.0)], [0], expert, 1)
    chunk = runner.chunk_program(alg, 2)
    state, metrics = sweep.state, []
    for c in range(2):
      state, m = chunk(sweep.hparams, state, jax.random.split(jax.random.PRNGKey(c), 1),
                       sweep.expert_data)
      metrics.append(jax.device_get(m))
    runs.append((state.replace(ppo=state.ppo.replace(env_state=None)), metrics))
  (plain, plain_metrics), (guarded, guarded_metrics) = runs
  close = lambda x, y, name="": np.testing.assert_allclose(x, y, rtol=1e-4, atol=1e-6,
                                                           err_msg=name)
  for x, y in zip(jax.tree.leaves(plain), jax.tree.leaves(guarded), strict=True):
    close(x, y)
  for before, after in zip(plain_metrics, guarded_metrics):
    assert set(after) == set(before) and (after[nonfinite.METRIC] == 0).all()
    for name in before:
      close(before[name], after[name], name)
