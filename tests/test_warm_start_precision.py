"""benchmarks/warm_start_precision.py on the CPU probe task: run.py's warm-started policies
made and scored under every pair of precisions, the table and json agreeing, and user
errors as one line."""

import json

import numpy as np
import warm_start_precision as probe  # benchmarks/ is on pytest's pythonpath (pyproject)

from cgail_jax.host import cli


def test_every_pair_of_precisions_scores_runs_warm_start(tmp_path, monkeypatch):
  import common
  monkeypatch.setattr(common, "RESULTS", tmp_path)
  # on the CPU highest is default; the emulated TF32 rounding is the other precision here
  md = probe.main(probe.Args(env="pointmass", seeds=2, precisions="default,tf32-emulated",
                             eval_episodes=2, init_from_bc=300))
  data = json.loads(md.with_suffix(".json").read_text())
  pairs = [(c["made"], c["scored"]) for c in data["scores"]]
  assert pairs == [("default", "default"), ("default", "tf32-emulated"),
                   ("tf32-emulated", "default"), ("tf32-emulated", "tf32-emulated")]
  text = md.read_text()
  for c in data["scores"]:
    assert len(c["normalized_score"]) == 2
    # BC on the point mass's demos starts near the expert (a fresh policy scores about 0)
    assert min(c["normalized_score"]) > 0.8, c
    assert f"{np.mean(c['normalized_score']):.3f} (" in text
  header = next(line for line in text.splitlines() if line.startswith("| seed |"))
  assert header == ("| seed | made default, scored default | made default, scored "
                    "tf32-emulated | made tf32-emulated, scored default | made tf32-emulated, "
                    "scored tf32-emulated |")


def test_bad_precisions_or_a_task_without_a_warm_start_is_one_line(capsys):
  assert cli.guarded(lambda: probe.main(probe.Args(precisions="default,tf32"))) == 2
  err = capsys.readouterr().err
  assert err.count("\n") == 1 and "--precisions 'default,tf32': expected distinct names" in err
  assert cli.guarded(lambda: probe.main(probe.Args(env="hopper"))) == 2
  err = capsys.readouterr().err
  assert err.count("\n") == 1 and "--env 'hopper': its recipe has no warm start" in err
