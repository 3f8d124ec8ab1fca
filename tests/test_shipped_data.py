"""The shipped data/: each demo file is the one its sidecar hashed, named by its task, and
made by the expert shipped beside it (a Playground task's too, without the extra)."""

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
