"""Normalised scores from a demo sidecar (cgail_jax/data/scores.py), the sidecar's commit, and
every shipped demo set loading: the parts of the data layer beside the demo file format
(tests/test_demos.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cgail_jax import envs
from cgail_jax.data import demos, scores

from test_demos import TASK, make_meta, make_trajectories, saved  # noqa: F401 -- the fixture too


@pytest.mark.parametrize("kind", ["float", "numpy64", "numpy32", "jax"])
def test_normalized_score_is_0_at_random_and_1_at_expert(saved, kind):
  meta = saved[2]
  lo, hi = meta["random_return_mean"], meta["expert_return_mean"]
  convert = {"float": float, "numpy64": np.float64, "jax": lambda v: jnp.asarray([v]),
             "numpy32": lambda v: np.asarray([v, v], np.float32)}[kind]
  for value, want in ((lo, 0.0), (hi, 1.0)):
    got = scores.normalized_score(convert(value), meta)
    assert np.all(np.asarray(got) == want), (kind, got)
  mid = scores.normalized_score(convert((lo + hi) / 2), meta)
  np.testing.assert_allclose(mid, 0.5, rtol=1e-6)
  if kind == "jax":
    jitted = jax.jit(lambda r: scores.normalized_score(r, meta))(jnp.asarray([hi]))
    assert float(jitted[0]) == 1.0


def test_normalized_score_from_task_and_errors(saved, monkeypatch):
  meta = saved[2]
  monkeypatch.setenv(demos.DATA_DIR_ENV, str(saved[3]))
  demos.demo_path(TASK).unlink()  # the task form reads only the sidecar
  assert scores.normalized_score(meta["expert_return_mean"], TASK) == 1.0
  with pytest.raises(ValueError, match="expert_return_mean == random_return_mean == 5.0"):
    scores.normalized_score(1.0, {"random_return_mean": 5.0, "expert_return_mean": 5.0})
  with pytest.raises(ValueError, match="lacks"):
    scores.normalized_score(1.0, {"random_return_mean": 5.0})


def test_git_commit_is_best_effort(tmp_path):
  meta = make_meta()
  del meta["git_commit"]
  got = demos.save(tmp_path / "a.npz", make_trajectories()[0], meta)["git_commit"]
  head = got.removesuffix("-dirty") if got else got
  assert got is None or (len(head) == 40 and int(head, 16) >= 0)


@pytest.mark.parametrize("task", sorted(envs.TASKS))
def test_shipped_demos_load(task):
  path = demos.REPO_ROOT / "data" / "demos" / f"{task}.npz"
  if not path.exists():
    pytest.skip(f"{path} not shipped yet")
  ed = demos.load(task, path=path)
  spec = envs.TASKS[task]
  assert ed.obs.shape[1] == ed.next_obs.shape[1] == spec.observation_size
  assert ed.action.shape[1] == spec.action_size
  assert ed.meta["num_transitions"] == ed.obs.shape[0]
  assert ed.meta["num_random_episodes"] >= demos.MIN_RANDOM_EPISODES
  assert ed.meta["expert_return_mean"] > ed.meta["random_return_mean"]
