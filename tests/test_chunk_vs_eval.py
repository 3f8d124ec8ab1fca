"""benchmarks/chunk_vs_eval.py on the CPU probe task: run.py's program timed in training
and in evaluation, the table and json agreeing, and a bad --repeats as one line."""

import json

import numpy as np
import chunk_vs_eval as bench  # benchmarks/ is on pytest's pythonpath (pyproject)

from cgail_jax.host import cli


def test_a_chunk_and_an_evaluation_are_timed_after_compiling(tmp_path, monkeypatch):
  import common
  monkeypatch.setattr(common, "RESULTS", tmp_path)
  md = bench.main(bench.Args(env="pointmass", k="0,1", seeds=1, chunks=40, eval_episodes=2,
                             repeats=2))
  data = json.loads(md.with_suffix(".json").read_text())
  assert data["runs"] == 2 and len(data["train_s"]) == len(data["eval_s"]) == 2
  # the recipe's 400,000 steps in 40 chunks of whole 1,280-step iterations
  assert (data["iterations"], data["env_steps_per_run"]) == (8, 10_240)
  assert all(t > 0 for t in data["train_s"] + data["eval_s"])
  text = md.read_text()
  train, evaluation = float(np.median(data["train_s"])), float(np.median(data["eval_s"]))
  assert f"The evaluation is {evaluation / train:.2f}x a chunk's training" in text
  assert "matmul precision JAX default" in text


def test_bad_repeats_is_one_line(capsys):
  assert cli.guarded(lambda: bench.main(bench.Args(repeats=0))) == 2
  err = capsys.readouterr().err
  assert err == "error: --repeats must be >= 1, got 0\n"
