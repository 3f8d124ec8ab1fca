"""The shipped data/: each demo file is the one its sidecar hashed, named by its task, and
made by the expert shipped beside it (a Playground task's too, without the extra)."""

import csv
import json

import pytest

from cgail_jax import envs
from cgail_jax.data import demos

SHIPPED = sorted((demos.REPO_ROOT / "data" / "demos").glob("*.npz"))


@pytest.mark.parametrize("npz", SHIPPED, ids=lambda p: p.stem)
def test_each_shipped_demo_file_matches_its_sidecar_and_its_expert(npz):
  # the registry is not consulted, so a Playground task's files are checked without the extra
  meta = json.loads(demos.sidecar_path(npz).read_text())
  arrays = demos._open_npz(npz)
  assert demos.checksum(arrays) == meta["sha256"]
  assert envs.file_name(meta["task"]) == npz.stem
  assert arrays["obs"].shape[1] == meta["observation_size"]
  assert arrays["acts"].shape[1] == meta["action_size"]
  expert = json.loads((npz.parents[1] / "experts" / npz.stem / "expert.json").read_text())
  assert expert["task"] == meta["task"]
  assert expert["observation_size"] == meta["observation_size"]
  assert meta["expert_info"]["eval_return_mean"] == expert["eval_return_mean"]


def test_cheetahruns_training_table_and_data_row_are_its_files():
  # benchmarks/results' per-chunk table and data/README.md's row, against the run and files
  name = "expert_training_playground_cheetahrun-h100"
  folder = demos.REPO_ROOT / "benchmarks" / "results" / name
  with open(folder / "metrics.csv", newline="") as f:
    rows = list(csv.DictReader(f))
  text = (folder.parent / f"{name}.md").read_text()
  for i, x in enumerate(rows, 1):
    assert (f"| {i} | {float(x['env_steps']) / 1e6:.1f}M | {float(x['eval/return_mean']):.1f} "
            f"+- {float(x['eval/return_std']):.1f} | {float(x['env/episode_return']):.1f} | "
            f"{float(x['time/wall_s']):.0f} |") in text
  expert = json.loads((demos.REPO_ROOT / "data" / "experts" / "playground__CheetahRun"
                       / "expert.json").read_text())
  side = json.loads((demos.REPO_ROOT / "data" / "demos" / "playground__CheetahRun.json")
                    .read_text())
  ran = json.loads((folder / "eval.json").read_text())
  assert {k: expert[k] for k in ran} == ran  # the shipped expert is that run's
  row = (f"| playground:CheetahRun | {expert['eval_return_mean']:.1f} +- "
         f"{expert['eval_return_std']:.1f} ({expert['eval_episodes']} episodes) | "
         f"{side['expert_return_mean']:.1f} +- {side['expert_return_std']:.1f} | "
         f"{side['random_return_mean']:.1f} +- {side['random_return_std']:.1f} | "
         f"{expert['env_steps'] / 1e6:.1f}M (best of {expert['chunks']} chunks;")
  assert row in (demos.REPO_ROOT / "data" / "README.md").read_text()
