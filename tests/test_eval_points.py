"""--eval-points: BC and DAgger (reproduce.py's defaults) evaluated after a few chunks, the
last always among them, with the scores an every-chunk run takes at those chunks (same
states, same keys); a run a time limit stops after a skipped chunk is evaluated there."""

import csv
import json

import pytest

from cgail_jax.host import loop, runner
from cgail_jax.host.config import RunConfig
from paper import programs

BC = dict(env="pointmass", algo="bc", k="0", seeds=2, num_envs=16, eval_episodes=4,
          chunks=4, total_steps=400)
SCORE = "eval/normalized_score[k=0,seed=1]"


def rows(run_dir):
  with open(run_dir / "metrics.csv", newline="") as f:
    return list(csv.DictReader(f))


@pytest.mark.parametrize("chunks, points, expected", [
    (10, 3, {3, 6, 9}), (10, 1, {9}), (4, 2, {1, 3}), (4, None, {0, 1, 2, 3}),
    (2, 3, {0, 1}), (20, 20, set(range(20)))])
def test_evaluations_are_spread_evenly_and_the_last_chunk_is_always_one(chunks, points,
                                                                       expected):
  assert loop.evaluation_chunks(chunks, points) == expected


@pytest.fixture(scope="module")
def every_chunk(tmp_path_factory):
  return runner.run(RunConfig(**BC, out=tmp_path_factory.mktemp("bc") / "every"))


def test_the_chunks_evaluated_score_as_when_every_chunk_is(every_chunk, tmp_path):
  sparse = runner.run(RunConfig(**BC, eval_points=2, out=tmp_path / "sparse"))
  full, few = rows(every_chunk), rows(sparse)
  assert [r["env_steps"] for r in few] == [r["env_steps"] for r in full]  # every chunk logged
  assert [r[SCORE] for r in few] == ["", full[1][SCORE], "", full[3][SCORE]]
  assert [r["bc/loss"] for r in few] == [r["bc/loss"] for r in full]  # training untouched
  final = lambda d: json.loads((d / "eval.json").read_text())["runs"]
  assert final(sparse) == final(every_chunk)


def test_a_run_stopped_after_a_skipped_chunk_is_evaluated_there(every_chunk, tmp_path):
  stopped = runner.run(RunConfig(**BC, eval_points=1, max_seconds=0.0, out=tmp_path / "cut"))
  [row] = rows(stopped)  # max_seconds=0: one chunk, which --eval-points 1 would skip
  assert row[SCORE] == rows(every_chunk)[0][SCORE] != ""
  ev = json.loads((stopped / "eval.json").read_text())
  assert ev["chunks_done"] == 1
  assert f"{ev['runs'][1]['normalized_score']:.6g}" == row[SCORE]


def test_reproduce_evaluates_bc_and_dagger_at_a_few_points_and_the_rest_every_chunk():
  plan = {p.name: p.config.eval_points for p in programs.plan(programs.Args(env="hopper"))}
  assert plan == {"cgail": None, "cgail_warm": None, "airl": None,
                  "bc": programs.BASELINE_EVAL_POINTS,
                  "dagger": programs.BASELINE_EVAL_POINTS}
