"""Table 1's job ledger (experiments/paper/jobs.py): a job folder is read into its card,
its wall time (the last process's exit) and the one job id its trees record; a task's tree
is assembled from the one ledger tree that finished each of the paper's programs. Trees
made by hand, a method folder each, no jax."""

import json

import pytest

from paper import jobs

TASK = "hopper"
PROGRAMS = {"cgail": ["cgail_k0.1", "cgail_k1", "cgail_k10", "gail"], "airl": ["airl"],
            "bc": ["bc"], "dagger": ["dagger"]}
REFERENCE = {"random_return_mean": 1.0, "random_return_std": 0.5,
             "expert_return_mean": 9.0, "expert_return_std": 0.1}


def write_json(path, obj):
  path.parent.mkdir(parents=True, exist_ok=True)
  path.write_text(json.dumps(obj))


def job(results, name, seconds, programs, cut=()):
  """A job folder holding one tree of ``programs``, those in ``cut`` short of their last
  chunk."""
  tree = results / "jobs" / name / f"r_{TASK}_{'_'.join(programs)}" / TASK
  write_json(tree / "reference.json", REFERENCE)
  write_json(tree / "run.json", {
      "task": TASK, "job": f"programs-{name}", "device": "1x NVIDIA H100 80GB HBM3 (gpu)",
      "programs": {p: {"methods": PROGRAMS[p], "run_wall_s": 10.0} for p in programs}})
  for p in programs:
    for m in PROGRAMS[p]:
      write_json(tree / m / "eval.json", {"chunks": 20, "chunks_done": 19 if p in cut else 20})
  (results / "jobs" / name / "job.txt").write_text(
      "# bash experiments/paper/table1_job.sh ...\nGPU 0: NVIDIA H100 80GB HBM3 (UUID: GPU-1)\n"
      + "".join(f"{TASK}_{p}: done at {seconds - i} s\n" for i, p in enumerate(programs)))
  return tree


def test_a_job_folder_is_read_and_a_foreign_one_refused(tmp_path):
  job(tmp_path, "a", 30, ["bc", "dagger"])
  (j,) = jobs.ledger(tmp_path)
  assert (j.name, j.card, j.seconds, j.job_id) == ("a", "NVIDIA H100 80GB HBM3", 30.0,
                                                   "programs-a")
  (tmp_path / "jobs" / "a" / "job.txt").write_text("GPU 0: NVIDIA H100 (UUID: GPU-1)\n")
  with pytest.raises(ValueError, match="no process exit"):
    jobs.ledger(tmp_path)
  assert jobs.ledger(tmp_path / "none") == []


def test_a_task_tree_takes_each_program_from_the_job_that_finished_it(tmp_path):
  job(tmp_path, "a", 40, ["cgail", "airl"], cut=("cgail", "airl"))
  job(tmp_path, "b", 50, ["bc", "dagger"])
  with pytest.raises(ValueError, match="no finished cgail, airl"):
    jobs.assemble(tmp_path, TASK)
  job(tmp_path, "c", 60, ["cgail"])
  job(tmp_path, "d", 55, ["airl"])
  into = jobs.assemble(tmp_path, TASK)
  run = json.loads((into / "run.json").read_text())
  assert {s["job"]: s["programs"] for s in run["sources"]} == {
      "programs-b": ["bc", "dagger"], "programs-c": ["cgail"], "programs-d": ["airl"]}
  assert {d.name for d in into.iterdir() if d.is_dir()} == {
      m for ms in PROGRAMS.values() for m in ms}
  assert sum(j.seconds for j in jobs.ledger(tmp_path)) == 40 + 50 + 60 + 55  # a's counts too
  with pytest.raises(FileExistsError, match="--force"):
    jobs.assemble(tmp_path, TASK)


def test_a_program_finished_twice_or_a_tree_half_cut_is_refused(tmp_path):
  job(tmp_path, "a", 40, ["cgail", "airl", "bc", "dagger"])
  job(tmp_path, "b", 40, ["bc"])
  with pytest.raises(ValueError, match="bc finished in both"):
    jobs.assemble(tmp_path, TASK)
  other = tmp_path / "other"
  job(other, "a", 40, ["cgail", "airl"])
  job(other, "b", 40, ["bc", "dagger"], cut=("dagger",))
  with pytest.raises(ValueError, match="dagger short of its last chunk"):
    jobs.assemble(other, TASK)
