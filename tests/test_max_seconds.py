"""--max-seconds bounds the whole process, the work after the loop included: a run whose final
evaluation would take longer than a chunk (--eval-points 1 leaves it after the loop) stops
training early enough that it ends within the limit and one chunk."""

import json
import time

import matplotlib.figure  # noqa: F401 -- imported here, not in the time of curves.png's draw
import numpy as np

from cgail_jax.data import demos
from cgail_jax.host import rundir, runner
from cgail_jax.host.config import RunConfig

STEP_SLEEP_S = 0.03
EPISODE_LENGTH = 100  # an evaluation: 100 steps of 30 ms, 3 s, against chunks of ~0.1 s

SLOW_ENV = f"""
import time
import jax
import matplotlib.figure  # noqa: F401 -- imported here, not in the time of curves.png's draw
import numpy as np
from cgail_jax.envs.probe import PointMass


class SlowPointMass(PointMass):
  episode_length = {EPISODE_LENGTH}

  def step(self, state, action):
    state = super().step(state, action)
    wait = lambda x: (time.sleep({STEP_SLEEP_S}), np.asarray(x))[1]
    obs = jax.pure_callback(wait, jax.ShapeDtypeStruct(state.obs.shape, state.obs.dtype),
                            state.obs, vmap_method="broadcast_all")
    return state.replace(obs=obs)


def make():
  return SlowPointMass()
"""


def test_a_final_evaluation_longer_than_a_chunk_fits_in_the_limit(tmp_path):
  (tmp_path / "slow_env.py").write_text(SLOW_ENV)
  task = f"{tmp_path / 'slow_env.py'}:make"
  rng = np.random.default_rng(0)
  lengths = [10, 10]
  trajectories = demos.Trajectories.from_episodes(
      [rng.uniform(-1, 1, (n + 1, 2)).astype(np.float32) for n in lengths],
      [rng.uniform(-1, 1, (n, 2)).astype(np.float32) for n in lengths],
      [np.ones(n, np.float32) for n in lengths], [False, False])
  npz = tmp_path / "demos.npz"
  demos.save(npz, trajectories, {"task": task, "solver": {},
                                 "random_returns": rng.normal(size=50).tolist()})
  limit = 13.0
  start = time.time()
  path = runner.run(RunConfig(env=task, algo="bc", demos=npz, chunks=1000, total_steps=10_000,
                              eval_points=1, eval_episodes=2, max_seconds=limit,
                              out=tmp_path / "run"))
  took = time.time() - start
  wall = rundir.read_metrics(path)["time/wall_s"]
  done = json.loads((path / "eval.json").read_text())["chunks_done"]
  assert done < 1000 and len(wall) == done  # stopped early, evaluated after the loop
  chunk = max(np.diff(wall), default=wall[0])  # the slowest after the first (it compiled)
  # the limit, one chunk, and 1.5 s for the writing at the end (curves.png, eval.json)
  assert took <= limit + chunk + 1.5, (took, chunk)
