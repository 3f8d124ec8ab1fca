"""curves.png: every run of a sweep read from metrics.csv, and the pointmass run redraws it
after a chunk once curves.EVERY_S have passed, and when it stops."""

import csv
import json

import numpy as np
import pytest
from PIL import Image

from cgail_jax.host import curves, runner
from cgail_jax.host.config import RunConfig

LABELS = ["k=0,seed=0", "k=10,seed=0"]


def write_run(path, rows, labels=LABELS, algo="cgail"):
  path.mkdir(parents=True, exist_ok=True)
  (path / "config.json").write_text(json.dumps({"args": {"env": "hopper", "algo": algo},
                                                "runs": labels}))
  names = list(dict.fromkeys(k for r in rows for k in r))
  with open(path / "metrics.csv", "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(names)
    for r in rows:
      w.writerow([r.get(n, "") for n in names])
  return path


def sweep_rows(n=4):
  rows = []
  for i in range(n):
    row = {"env_steps": 1000 * (i + 1), "time/wall_s": 2.0 * (i + 1),
           "eval/normalized_score": 0.5 * i, "disc/expert_D": 0.6, "disc/policy_D": 0.4}
    for j, label in enumerate(LABELS):
      row[f"eval/normalized_score[{label}]"] = 0.1 * i * (j + 1)
      row[f"disc/expert_D[{label}]"] = 0.7 - 0.1 * j
      row[f"disc/policy_D[{label}]"] = 0.3 + 0.1 * j
    rows.append(row)
  return rows


def test_per_run_columns_are_read_by_label(tmp_path):
  rows = sweep_rows()
  rows[1].pop("disc/policy_D[k=10,seed=0]")  # a blank cell stays in line, as NaN
  columns = curves.read_columns(write_run(tmp_path / "run", rows))
  score = curves.per_run(columns, "eval/normalized_score", LABELS)
  assert list(score) == LABELS
  np.testing.assert_allclose(score["k=10,seed=0"], [0.0, 0.2, 0.4, 0.6])
  d = curves.per_run(columns, "disc/policy_D", LABELS)["k=10,seed=0"]
  assert len(d) == len(columns["env_steps"]) == 4 and np.isnan(d[1]) and d[2] == 0.4
  # one run: the plain column under its label; none: nothing
  assert list(curves.per_run({"disc/expert_D": d}, "disc/expert_D", ["k=1,seed=0"])) == [
      "k=1,seed=0"]
  assert curves.per_run(columns, "ppo/nothing", LABELS) == {}


def test_plot_draws_three_panels_with_d_and_two_without(tmp_path):
  sweep = curves.plot(write_run(tmp_path / "sweep", sweep_rows()))
  assert sweep == tmp_path / "sweep" / "curves.png"
  bc_rows = [{"env_steps": 10 * (i + 1), "time/wall_s": i + 1.0,
              "eval/normalized_score[k=0,seed=0]": 0.3 * i} for i in range(3)]
  bc = curves.plot(write_run(tmp_path / "bc", bc_rows, ["k=0,seed=0"], algo="bc"))
  with Image.open(sweep) as a, Image.open(bc) as b:
    assert a.format == b.format == "PNG"
    assert a.size[1] == b.size[1] and a.size[0] == pytest.approx(1.5 * b.size[0], rel=0.01)
  assert not list(tmp_path.glob("*/*.tmp"))
  assert curves.plot(write_run(tmp_path / "empty", [])) is None  # no row yet: no picture


def test_each_diagnostic_a_run_has_adds_a_panel_three_to_a_row(tmp_path):
  rows = sweep_rows()
  for r in rows:  # one diagnostic, per run, one cell blank (no episode ended): a 4th panel
    r.update({f"env/episode_length[{label}]": 1000.0 for label in LABELS})
  rows[0]["env/episode_length[k=0,seed=0]"] = ""
  with Image.open(curves.plot(write_run(tmp_path / "one", rows))) as im:
    assert im.size == (3 * 420, 2 * 340)
  with Image.open(curves.plot(write_run(tmp_path / "none", sweep_rows()))) as im:
    assert im.size == (3 * 420, 340)


def test_update_warns_and_training_goes_on(tmp_path, monkeypatch, capsys):
  monkeypatch.setattr(curves, "plot", lambda path: 1 / 0)
  curves.update(tmp_path)
  assert "curves.png not drawn: ZeroDivisionError" in capsys.readouterr().err


def test_pointmass_run_redraws_curves_at_most_every_interval_and_at_the_end(tmp_path,
                                                                           monkeypatch):
  # test_runner_pointmass's configuration; its straight run checks the zero interval (a
  # draw after every chunk), this one an interval no chunk reaches (the end's draw alone)
  drawn = []
  plot = curves.plot
  monkeypatch.setattr(curves, "plot", lambda path: drawn.append(
      (plot(path), len(curves.read_columns(path)["env_steps"]))))
  monkeypatch.setattr(curves, "EVERY_S", 1e9)
  path = runner.run(RunConfig(env="pointmass", algo="cgail", k="0,1", num_envs=16,
                              eval_episodes=4, chunks=2, total_steps=2 * 2 * 320,
                              out=tmp_path / "run"))
  assert drawn == [(path / "curves.png", 2)]  # chunks drawn
  with Image.open(path / "curves.png") as im:
    # the score twice, D, and the five diagnostics (curves.DIAGNOSTICS), three a row
    assert im.format == "PNG" and im.size == (3 * 420, 3 * 340)
