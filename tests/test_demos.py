"""Demos on disk: bit-exact round trips, every corruption caught, scores (imitation's formats:
test_imitation_io.py).

CPU only and fast: synthetic trajectories with the real task sizes, no MJX env is built.
"""

import json
import os
import stat

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cgail_jax import envs
from cgail_jax.data import demos

TASK = "hopper"  # obs 11, act 3
LENGTHS = (7, 3, 5)  # the 3-step one terminates early; the others hit the time limit
TERMINAL = (False, True, False)


def make_trajectories(task=TASK, lengths=LENGTHS, terminal=TERMINAL, rewards=True, seed=0):
  spec = envs.TASKS[task]
  rng = np.random.default_rng(seed)
  obs = [rng.normal(size=(t + 1, spec.observation_size)).astype(np.float32) for t in lengths]
  acts = [rng.uniform(-1, 1, size=(t, spec.action_size)).astype(np.float32) for t in lengths]
  rews = [rng.normal(1.0, 0.5, size=t).astype(np.float32) for t in lengths] if rewards else None
  return demos.Trajectories.from_episodes(obs, acts, rews, terminal), obs, acts, rews


def make_meta(task=TASK, **extra):
  random_returns = np.linspace(-20.0, 10.0, demos.MIN_RANDOM_EPISODES)
  return {"task": task, "solver": {"solver": "newton", "iterations": 4, "ls_iterations": 8},
          "random_returns": random_returns, "git_commit": "0" * 40, **extra}


@pytest.fixture
def saved(tmp_path):
  t = make_trajectories()[0]
  path = demos.demo_path(TASK, data_dir=tmp_path)
  meta = demos.save(path, t, make_meta())
  return t, path, meta, tmp_path


def rewrite(path, **changes):
  """Rewrites the npz with some arrays changed (None drops one) and re-signs the sidecar,
  so that the check after the checksum is what fires."""
  with np.load(path) as npz:
    arrays = {k: npz[k] for k in npz.files}
  arrays.update(changes)
  arrays = {k: v for k, v in arrays.items() if v is not None}
  np.savez(path, **arrays)
  side = demos.sidecar_path(path)
  meta = json.loads(side.read_text())
  meta["sha256"] = demos.checksum(arrays)
  side.write_text(json.dumps(meta))


def edit_sidecar(path, **changes):
  side = demos.sidecar_path(path)
  meta = json.loads(side.read_text())
  meta.update(changes)
  side.write_text(json.dumps(meta))


def test_round_trip_is_bit_exact(saved):
  t, path, meta, tmp_path = saved
  back, back_meta = demos.read_trajectories(TASK, data_dir=tmp_path)
  for key, a in t.arrays().items():
    b = back.arrays()[key]
    assert b.dtype == a.dtype and b.shape == a.shape, key
    assert a.tobytes() == b.tobytes(), key
  np.testing.assert_array_equal(back.lengths, LENGTHS)
  assert back_meta == meta
  # The npz is the imitation layout and loads without pickle.
  with np.load(path, allow_pickle=False) as npz:
    assert sorted(npz.files) == ["acts", "indices", "obs", "rews", "terminal"]
    np.testing.assert_array_equal(npz["indices"], [7, 10])
    assert npz["obs"].shape == (sum(LENGTHS) + 3, 11)


def test_sidecar_fields(saved):
  t, path, meta, _ = saved
  on_disk = json.loads(demos.sidecar_path(path).read_text())
  assert on_disk == meta
  rets = [r.astype(np.float64).sum() for r in make_trajectories()[3]]
  assert meta["expert_return_mean"] == pytest.approx(np.mean(rets), rel=1e-12)
  assert meta["expert_return_std"] == pytest.approx(np.std(rets), rel=1e-12)
  assert meta["random_return_mean"] == pytest.approx(-5.0, abs=1e-12)
  assert meta["num_random_episodes"] == 50
  assert (meta["observation_size"], meta["action_size"]) == (11, 3)
  assert meta["num_trajectories"] == 3 and meta["num_transitions"] == 15
  assert meta["num_terminal"] == 1
  assert meta["trajectory_lengths"] == {"min": 3, "max": 7, "mean": 5.0}
  assert meta["solver"]["ls_iterations"] == 8
  assert meta["git_commit"] == "0" * 40 and meta["format_version"] == 1
  assert meta["has_rewards"] is True and meta["created"].endswith("+00:00")
  assert meta["sha256"] == demos.checksum(t.arrays())


def test_load_transitions_match_a_python_loop(saved):
  _, _, _, tmp_path = saved
  _, obs, acts, rews = make_trajectories()
  ed = demos.load(TASK, data_dir=tmp_path)
  exp_obs, exp_next, exp_done = [], [], []
  for o, term in zip(obs, TERMINAL):
    for i in range(len(o) - 1):
      exp_obs.append(o[i])
      exp_next.append(o[i + 1])
      exp_done.append(float(term and i == len(o) - 2))
  np.testing.assert_array_equal(ed.obs, np.stack(exp_obs))
  np.testing.assert_array_equal(ed.next_obs, np.stack(exp_next))
  np.testing.assert_array_equal(ed.action, np.concatenate(acts))
  np.testing.assert_array_equal(ed.done, exp_done)
  assert ed.done.dtype == jnp.float32 and ed.obs.dtype == jnp.float32
  assert float(ed.done.sum()) == 1.0 and float(ed.done[9]) == 1.0
  np.testing.assert_allclose(ed.trajectory_returns, [r.sum() for r in rews], rtol=1e-6)
  assert ed.meta["task"] == TASK


def test_sample_shapes_and_rows_from_the_data(saved):
  ed = demos.load(TASK, data_dir=saved[3])
  batch = jax.jit(demos.sample, static_argnums=2)(ed, jax.random.key(0), 256)
  obs, action, next_obs, done = batch
  assert obs.shape == next_obs.shape == (256, 11) and action.shape == (256, 3)
  assert done.shape == (256,)
  rows = np.concatenate([ed.obs, ed.action, ed.next_obs, ed.done[:, None]], axis=1)
  got = np.concatenate([obs, action, next_obs, done[:, None]], axis=1)
  matches = (got[:, None, :] == rows[None, :, :]).all(-1)
  assert matches.any(1).all()  # each sampled row is a whole transition of the data
  assert len(np.unique(matches.argmax(1))) == ed.num_transitions  # 256 draws hit all 15


def test_missing_files(tmp_path, saved):
  with pytest.raises(demos.DemoError, match=r"walker2d\.npz: no such demo file"):
    demos.load("walker2d", data_dir=saved[3])
  path = saved[1]
  demos.sidecar_path(path).unlink()
  with pytest.raises(demos.DemoError, match=r"hopper\.json: no such sidecar file"):
    demos.load(TASK, path=path)


def test_flipped_byte_is_a_checksum_mismatch(saved):
  _, path, _, _ = saved
  with np.load(path) as npz:
    arrays = {k: npz[k] for k in npz.files}
  arrays["obs"].reshape(-1).view(np.uint8)[123] ^= 1  # one bit of one value
  np.savez(path, **arrays)
  with pytest.raises(demos.DemoError, match="checksum mismatch"):
    demos.load(TASK, path=path)
  arrays["obs"].reshape(-1).view(np.uint8)[123] ^= 1
  np.savez(path, **arrays)
  demos.load(TASK, path=path)  # restored, bit for bit


def test_flipped_byte_anywhere_in_the_file(saved):
  """Either the load fails with one of the two messages, or the flipped byte was zip
  metadata that does not touch the arrays (e.g. a timestamp) and they are bit for bit."""
  t, path, _, _ = saved
  good = path.read_bytes()
  failures = 0
  for i in range(0, len(good), max(1, len(good) // 300)):
    raw = bytearray(good)
    raw[i] ^= 0xFF
    path.write_bytes(bytes(raw))
    try:
      back, _ = demos.read_trajectories(TASK, path=path)
    except demos.DemoError as e:
      assert "not a readable npz" in str(e) or "checksum mismatch" in str(e), str(e)
      failures += 1
      continue
    for key, a in t.arrays().items():
      assert back.arrays()[key].tobytes() == a.tobytes(), (i, key)
  assert failures > 0


def test_episode_lengths_must_agree():
  _, obs, acts, rews = make_trajectories()
  with pytest.raises(demos.DemoError, match="episode 1: 4 obs, 3 actions, 5 rewards"):
    demos.Trajectories.from_episodes(obs, acts, [rews[0], rews[2], rews[1]], TERMINAL)


def test_changed_value_and_dtype_are_checksum_mismatches(saved):
  _, path, _, _ = saved
  with np.load(path) as npz:
    arrays = {k: npz[k] for k in npz.files}
  base = demos.checksum(arrays)
  assert demos.checksum({**arrays, "rews": arrays["rews"] + np.float32(1e-6)}) != base
  assert demos.checksum({**arrays, "indices": arrays["indices"].astype(np.int32)}) != base
  assert demos.checksum({**arrays, "acts": arrays["acts"].reshape(-1, 1)}) != base
  arrays["terminal"] = ~arrays["terminal"]
  np.savez(path, **arrays)
  with pytest.raises(demos.DemoError, match="checksum mismatch"):
    demos.load(TASK, path=path)


def test_truncated_file_is_not_readable(saved):
  path = saved[1]
  path.write_bytes(path.read_bytes()[:100])
  with pytest.raises(demos.DemoError, match="not a readable npz"):
    demos.load(TASK, path=path)


def test_sidecar_naming_another_task(tmp_path):
  t = make_trajectories("walker2d")[0]
  demos.save(tmp_path / "hopper.npz", t, make_meta("walker2d"))
  with pytest.raises(demos.DemoError, match="sidecar is for task 'walker2d', not 'hopper'"):
    demos.load(TASK, path=tmp_path / "hopper.npz")


def test_wrong_sizes(saved):
  _, path, _, _ = saved
  edit_sidecar(path, observation_size=17)
  with pytest.raises(demos.DemoError, match=r"sizes \(17, 3\), task 'hopper' has \(11, 3\)"):
    demos.load(TASK, path=path)
  edit_sidecar(path, observation_size=11)
  with np.load(path) as npz:
    obs = npz["obs"]
  rewrite(path, obs=obs[:, :10])
  with pytest.raises(demos.DemoError, match=r"obs has shape \(18, 10\), expected \[rows, 11\]"):
    demos.load(TASK, path=path)


def test_nan_in_obs(saved):
  _, path, _, _ = saved
  with np.load(path) as npz:
    obs = npz["obs"].copy()
  obs[4, 2] = np.nan
  rewrite(path, obs=obs)
  with pytest.raises(demos.DemoError, match=r"hopper\.npz: obs has 1 NaN/inf values"):
    demos.load(TASK, path=path)


@pytest.mark.parametrize("indices, message", [
    ([7, 16], r"indices \[7, 16\] are not strictly increasing within \(0, 15\)"),
    ([10, 7], r"indices \[10, 7\] are not strictly increasing"),
    ([7], r"indices has shape \(1,\), expected \(2,\) for the 3 trajectories of terminal"),
])
def test_inconsistent_indices(saved, indices, message):
  rewrite(saved[1], indices=np.array(indices, np.int64))
  with pytest.raises(demos.DemoError, match=message):
    demos.load(TASK, path=saved[1])


def test_obs_rows_not_t_plus_one_per_trajectory(saved):
  _, path, _, _ = saved
  with np.load(path) as npz:
    obs = npz["obs"]
  rewrite(path, obs=obs[:-1])
  with pytest.raises(demos.DemoError, match=r"obs has 17 rows, expected 18 \(T \+ 1 per"):
    demos.load(TASK, path=path)


def test_rews_rows_and_missing_rews(saved):
  _, path, _, _ = saved
  with np.load(path) as npz:
    rews = npz["rews"]
  rewrite(path, rews=rews[:-2])
  with pytest.raises(demos.DemoError, match=r"rews has shape \(13,\), expected \(15,\)"):
    demos.load(TASK, path=path)
  rewrite(path, rews=None)
  with pytest.raises(demos.DemoError, match="has_rewards=True in the sidecar but rews is absent"):
    demos.load(TASK, path=path)


def test_unknown_task():
  with pytest.raises(demos.DemoError, match="unknown task 'hoper'; valid tasks: ant, "):
    demos.load("hoper")
  with pytest.raises(envs.UnknownTaskError):
    demos.load("hoper")


def test_every_error_is_one_line(saved):
  _, path, _, _ = saved
  edit_sidecar(path, task="ant")
  with pytest.raises(demos.DemoError) as info:
    demos.load(TASK, path=path)
  assert "\n" not in str(info.value) and str(path.with_suffix(".json")) in str(info.value)


def test_refuses_to_overwrite(saved):
  t, path, meta, _ = saved
  before = path.read_bytes()
  with pytest.raises(demos.DemoExistsError, match="already exists.*overwrite=True"):
    demos.save(path, t, make_meta())
  assert issubclass(demos.DemoExistsError, FileExistsError)
  assert path.read_bytes() == before
  t2 = make_trajectories(seed=1)[0]
  meta2 = demos.save(path, t2, make_meta(), overwrite=True)
  assert meta2["sha256"] != meta["sha256"]
  back, _ = demos.read_trajectories(TASK, path=path)
  assert back.obs.tobytes() == t2.obs.tobytes()
  assert sorted(p.name for p in path.parent.iterdir()) == ["hopper.json", "hopper.npz"]


def test_save_checks_meta(tmp_path):
  t = make_trajectories()[0]
  meta = make_meta()
  meta["random_returns"] = meta["random_returns"][:49]
  with pytest.raises(demos.DemoError, match="49 random episodes, need >= 50"):
    demos.save(tmp_path / "a.npz", t, meta)
  with pytest.raises(demos.DemoError, match="meta needs 'solver'"):
    demos.save(tmp_path / "a.npz", t, {**make_meta(), "solver": "tuned"})
  with pytest.raises(demos.DemoError, match="meta gives expert_return_mean=1.0 but the"):
    demos.save(tmp_path / "a.npz", t, make_meta(expert_return_mean=1.0))
  with pytest.raises(demos.DemoError, match="not JSON-serialisable"):
    demos.save(tmp_path / "a.npz", t, make_meta(policy=object()))
  with pytest.raises(demos.DemoError, match="meta gives num_trajectories=4"):
    demos.save(tmp_path / "a.npz", t, make_meta(num_trajectories=4))
  with pytest.raises(demos.DemoError, match=r"obs has shape \(18, 11\), expected \[rows, 17\]"):
    demos.save(tmp_path / "a.npz", t, make_meta("walker2d"))
  assert not list(tmp_path.iterdir())


def test_saved_files_are_readable_by_others(tmp_path):
  """Under a umask of 022 the npz and sidecar are 0644, as ``open`` would make them."""
  old = os.umask(0o022)
  try:
    path = tmp_path / "a.npz"
    demos.save(path, make_trajectories()[0], make_meta())
  finally:
    os.umask(old)
  for p in (path, demos.sidecar_path(path)):
    assert stat.S_IMODE(p.stat().st_mode) == 0o644, p


def test_data_dir_env_var(saved, monkeypatch):
  monkeypatch.setenv(demos.DATA_DIR_ENV, str(saved[3]))
  assert demos.demo_path(TASK) == saved[1]
  assert demos.load(TASK).num_transitions == 15
  monkeypatch.delenv(demos.DATA_DIR_ENV)
  assert demos.demo_path(TASK) == demos.REPO_ROOT / "data" / "demos" / "hopper.npz"


