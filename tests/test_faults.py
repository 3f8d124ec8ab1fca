"""A run's faults from outside: SIGINT and SIGTERM stop it between chunks with a
one-line --resume hint and exit 130 / 143; a process killed while writing a checkpoint
resumes from the one before; a reproduce.py task killed mid-way keeps the programs it
finished; OS errors on paths are one ``error:`` line and exit 2; --help is quiet, with one
default per flag."""

import errno
import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import orbax.checkpoint as ocp
import pytest

from cgail_jax import envs
from cgail_jax.host import cli, interrupts, rundir, runner
from cgail_jax.host.config import RunConfig
from paper import report, reproduce

from test_reproduce import SEEDS, TASK, read_json, tiny

ROOT = Path(__file__).resolve().parent.parent
RUN_PY = ROOT / "experiments" / "run.py"
CHUNKS = 3
# 10 PPO iterations a chunk: a chunk runs long enough (about a second here) for a signal
# sent as the first chunk's checkpoint completes to land inside the second.
CFG = dict(env="pointmass", algo="cgail", k="1", num_envs=16, eval_episodes=4, chunks=CHUNKS,
           total_steps=CHUNKS * 10 * 320)
FLAGS = [f"--{k.replace('_', '-')}={v}" for k, v in CFG.items()]
# BC, the cheapest run to build, where a test needs the host loop's stops and checkpoints
# but not a chunk that lasts (SIGTERM's) nor the adversarial state (its resume compares that)
BC_CFG = dict(env="pointmass", algo="bc", total_steps=CHUNKS * 10, chunks=CHUNKS,
              eval_episodes=2)


def final_leaves(path: Path) -> dict:
  _, ckpt = rundir.RunDir(path).latest_checkpoint()
  return ocp.StandardCheckpointer().restore((ckpt / "state" / "leaves").absolute())


def assert_same_run(a: Path, b: Path) -> None:
  la, lb = final_leaves(a), final_leaves(b)
  assert la.keys() == lb.keys()
  for name in la:
    np.testing.assert_array_equal(np.asarray(la[name]), np.asarray(lb[name]))
  ra = json.loads((a / "eval.json").read_text())
  rb = json.loads((b / "eval.json").read_text())
  assert ra["chunks_done"] == rb["chunks_done"] == CHUNKS
  assert [r["return_mean"] for r in ra["runs"]] == [r["return_mean"] for r in rb["runs"]]


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
  return runner.run(RunConfig(**CFG, out=tmp_path_factory.mktemp("straight") / "run"))


@pytest.fixture(scope="module")
def straight_bc(tmp_path_factory):
  return runner.run(RunConfig(**BC_CFG, out=tmp_path_factory.mktemp("straight_bc") / "run"))


def wait_for(predicate, process, seconds=240.0):
  deadline = time.time() + seconds
  while not predicate():
    assert process.poll() is None, process.communicate()
    assert time.time() < deadline, "timed out"
    time.sleep(0.02)


def signal_at_the_check_of_chunk(monkeypatch, signum, chunk):
  """Raise ``signum`` in this process inside the loop, as chunk ``chunk``'s metrics are
  checked (the handler is the one a real process installs)."""
  check, calls = rundir.check_finite, []

  def checked(metrics, where):
    calls.append(where)
    if len(calls) == chunk:
      signal.raise_signal(signum)
    check(metrics, where)

  monkeypatch.setattr(rundir, "check_finite", checked)


def assert_stopped_after_a_chunk_and_resumes(out, straight, err, name, script):
  """``err``: a run's stderr, stopped by signal ``name`` mid-chunk; its hinted resume
  (``python script --resume out``, run in this process) must end where an uninterrupted
  run does."""
  assert f"{name}: stopping after this chunk" in err  # the flag, not a hard stop
  last = err.strip().splitlines()[-1]
  match = re.fullmatch(rf"{name}: stopped after chunk (\d), whose checkpoint is kept; "
                       r"resume with: (.*)", last)
  assert match, last
  assert "Traceback" not in err
  done = int(match.group(1))
  assert 1 <= done < CHUNKS
  assert json.loads((out / "eval.json").read_text())["chunks_done"] == done
  assert len(rundir.read_metrics(out)["env_steps"]) == done
  assert shlex.split(match.group(2)) == ["python", script, "--resume", str(out)]
  runner.run(RunConfig(resume=out))  # the hinted command's run, in this process
  assert_same_run(straight, out)


def test_sigterm_mid_chunk_stops_after_it_and_resume_equals_an_uninterrupted_run(
    tmp_path, straight):
  """A real process and a real signal, as a scheduler sends it."""
  out = tmp_path / "run"
  process = subprocess.Popen([sys.executable, str(RUN_PY), *FLAGS, "--out", str(out)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             cwd=tmp_path)
  wait_for(lambda: (out / "checkpoints" / "chunk_000001" / "done").is_file(), process)
  process.send_signal(signal.SIGTERM)
  _, err = process.communicate(timeout=240)
  assert process.returncode == 143, err
  assert_stopped_after_a_chunk_and_resumes(out, straight, err, "SIGTERM", str(RUN_PY))


def test_sigint_mid_chunk_stops_after_it_and_resume_equals_an_uninterrupted_run(
    tmp_path, straight_bc, monkeypatch, capfd):
  """Ctrl-C in the second chunk, in this process (a real signal to a real process, and an
  adversarial run's resume, are SIGTERM's test)."""
  signal_at_the_check_of_chunk(monkeypatch, signal.SIGINT, 2)
  out = tmp_path / "run"
  assert cli.guarded(lambda: runner.run(RunConfig(**BC_CFG, out=out))) == 130
  monkeypatch.undo()
  script = interrupts.script_command(RUN_PY)[1]  # relative to the working directory
  # the handler writes to fd 2
  assert_stopped_after_a_chunk_and_resumes(out, straight_bc, capfd.readouterr().err,
                                           "SIGINT", script)


KILL_WHILE_SAVING_CHUNK_2 = """
import os, signal, sys, time
import orbax.checkpoint as ocp
from cgail_jax.host import runner
from cgail_jax.host.config import RunConfig
started = []
save, wait = ocp.StandardCheckpointer.save, ocp.StandardCheckpointer.wait_until_finished
def save_and_note(self, path, *args, **kwargs):
  save(self, path, *args, **kwargs)  # starts orbax's write in the background
  started.append(str(path))
def kill_while_chunk_2_is_written(self):
  if started and "chunk_000002" in started[-1]:
    chunk_dir = started[-1][:started[-1].index("chunk_000002") + len("chunk_000002")]
    for _ in range(200):  # orbax's thread makes the folder; a loaded CPU may lag
      if os.path.isdir(chunk_dir):
        break
      time.sleep(0.05)
    os.kill(os.getpid(), signal.SIGKILL)
  return wait(self)
ocp.StandardCheckpointer.save = save_and_note
ocp.StandardCheckpointer.wait_until_finished = kill_while_chunk_2_is_written
runner.run(RunConfig(**eval(sys.argv[1]), out=sys.argv[2]))
"""


def test_a_process_killed_while_writing_a_checkpoint_resumes_from_the_one_before(
    tmp_path, straight_bc):
  out = tmp_path / "run"
  killed = subprocess.run([sys.executable, "-c", KILL_WHILE_SAVING_CHUNK_2, repr(BC_CFG),
                           str(out)], capture_output=True, text=True, cwd=tmp_path)
  assert killed.returncode == -signal.SIGKILL, killed.stderr
  partial = out / "checkpoints" / "chunk_000002"
  assert partial.is_dir() and not (partial / "done").exists()  # killed mid-write
  assert rundir.RunDir.open(out).latest_checkpoint()[0] == 1
  assert len(rundir.read_metrics(out)["env_steps"]) == 2  # chunk 2 was logged, not saved
  runner.run(RunConfig(resume=out))
  assert_same_run(straight_bc, out)
  steps = rundir.read_metrics(out)["env_steps"]
  assert steps == rundir.read_metrics(straight_bc)["env_steps"]  # chunk 2's row once


def test_a_second_signal_stops_at_once_naming_the_last_checkpoint(tmp_path, capsys):
  run = rundir.RunDir.create(tmp_path / "run", {})
  command = ["python", "experiments/run.py", "--resume", str(run.path)]
  before = signal.getsignal(signal.SIGINT)  # SIG_IGN where the suite runs in the background

  def main():
    interrupts.watch(run.path, command, 4)
    with interrupts.stopping_between_chunks():
      signal.raise_signal(signal.SIGINT)  # the first: a flag
      assert interrupts.requested() == signal.SIGINT
      signal.raise_signal(signal.SIGINT)  # the second: out of the chunk now

  assert cli.guarded(main) == 130
  err = capsys.readouterr().err.strip().splitlines()
  assert err[-1] == ("SIGINT: stopped during the chunk after chunk 4, whose checkpoint is "
                     f"kept; resume with: python experiments/run.py --resume {run.path}")
  assert signal.getsignal(signal.SIGINT) == before  # handlers restored


def test_a_signal_before_the_loop_stops_at_once(capsys):
  def main():
    signal.raise_signal(signal.SIGTERM)
    raise AssertionError("not reached")

  assert cli.guarded(main) == 143
  assert capsys.readouterr().err.strip() == ("SIGTERM: stopped before a run directory "
                                             "was made; nothing to resume")


def test_out_under_a_file_is_one_line_and_exit_2(tmp_path, capsys):
  import tyro
  (tmp_path / "notes.txt").write_text("mine")
  argv = ["--env", "pointmass", "--out", str(tmp_path / "notes.txt" / "run")]
  code = cli.guarded(lambda: runner.run(tyro.cli(RunConfig, args=argv)))  # run.py's line
  assert code == 2
  assert capsys.readouterr().err.strip() == (
      f"error: --out {tmp_path}/notes.txt/run: {tmp_path}/notes.txt is a file, not a folder")
  assert (tmp_path / "notes.txt").read_text() == "mine"


def test_unwritable_out_is_one_line_and_exit_2(tmp_path, capsys):
  # The tests run as root, whom permission bits do not stop: /sys refuses even root a folder.
  code = cli.guarded(lambda: runner.run(RunConfig(**CFG, out=Path("/sys/cgail-run"))))
  err = capsys.readouterr().err.strip().splitlines()
  assert code == 2 and err == ["error: /sys/cgail-run: cannot write the run directory "
                               "there (operation not permitted)"]


def test_a_full_disk_while_saving_keeps_the_last_checkpoint(tmp_path, monkeypatch, capsys):
  from cgail_jax import checkpoint
  save = checkpoint.save_pytree
  saves = []

  def disk_full_on_the_second(path, tree):
    saves.append(path)
    if len(saves) == 2:
      raise OSError(errno.ENOSPC, "No space left on device", str(path))
    save(path, tree)

  monkeypatch.setattr(checkpoint, "save_pytree", disk_full_on_the_second)
  out = tmp_path / "run"
  code = cli.guarded(lambda: runner.run(RunConfig(**BC_CFG, out=out)))
  err = capsys.readouterr().err.strip().splitlines()
  assert code == 2
  assert err[-1] == (f"error: {out}/checkpoints/chunk_000002: checkpoint not written (no "
                     "space left on device); chunk 1's is kept")
  assert [c for c, _ in rundir.RunDir(out).checkpoints()] == [1]
  assert not (out / "checkpoints" / "chunk_000002").exists()
  assert len(rundir.read_metrics(out)["env_steps"]) == 2  # the rows written stay


def test_num_envs_that_do_not_split_name_the_nearest_that_do(capsys, tmp_path):
  code = cli.guarded(lambda: runner.run(RunConfig(**dict(CFG, num_envs=3),
                                                  out=tmp_path / "run")))
  err = capsys.readouterr().err.strip()
  assert code == 2 and err.endswith("try --num-envs 2 or 4"), err
  assert not (tmp_path / "run").exists()


def test_help_is_quiet_with_one_default_per_flag_and_every_task():
  helped = subprocess.run([sys.executable, str(RUN_PY), "--help"], capture_output=True,
                          text=True, env={**os.environ, "COLUMNS": "400"})
  assert helped.returncode == 0
  assert "warp" not in helped.stdout + helped.stderr
  rows = re.split(r"\n│ (?=--)", helped.stdout)
  flags = {re.match(r"--[\w-]+", r).group(0): " ".join(line.strip("│ ") for line in
                                                      r.splitlines()) for r in rows[1:]}
  assert len(flags) > 30
  for flag, text in flags.items():
    described = text.split(" ", 1)[1].replace("{default,smoke}", "").lower()
    assert described.count("default") <= 1 + described.count("(default: default)"), flag
  for task in envs.TASKS:
    assert task in flags["--env"], task
  for flag in ("--env", "--algo", "--k", "--seeds", "--preset", "--resume", "--force",
               "--init-from-bc", "--disc-updates"):
    assert flag in flags, flag


def test_the_cpu_note_makes_no_estimate_of_its_own(tmp_path, capsys):
  runner.run(RunConfig(**dict(BC_CFG, total_steps=20, chunks=2), out=tmp_path / "bc"))
  printed = capsys.readouterr()
  assert "likely to take" not in printed.err
  assert "a time estimate follows the first chunk" in printed.err
  assert re.search(r"first chunk: .* of it compiling; the 1 left should take about",
                   printed.out + printed.err)


def test_the_time_estimate_is_the_first_chunk_less_its_compilation(tmp_path, monkeypatch,
                                                                    capsys):
  import types

  import jax
  import jax.numpy as jnp

  from cgail_jax.host import curves, loop
  clock = types.SimpleNamespace(now=0.0)
  monkeypatch.setattr(loop, "time", types.SimpleNamespace(time=lambda: clock.now))
  # the fake chunks pass curves.EVERY_S every other chunk: redraws of a picture not under test
  monkeypatch.setattr(curves, "EVERY_S", float("inf"))

  def chunk_fn(state, key):
    if int(state) == 0:  # the first chunk compiles for 71 of its 95 s
      jax.monitoring.record_event_duration_secs(loop.COMPILE_EVENTS[-1], 71.0)
    clock.now += 95.0 if int(state) == 0 else 24.0
    return state + 1, key, {"loss": jnp.asarray(0.0)}

  loop.train_loop(rundir.RunDir.create(tmp_path / "run", {}), chunk_fn, jnp.asarray(0),
                  jnp.asarray(0), start_chunk=0, num_chunks=20, env_steps_per_chunk=1)
  printed = capsys.readouterr()
  lines = [l for l in (printed.out + printed.err).splitlines() if "first chunk" in l]
  assert lines == ["first chunk: 95 s, 71 s of it compiling; the 19 left should take "
                   "about 8 min at 24 s each"]


def test_train_expert_stops_on_sigterm_with_its_own_resume_command(tmp_path, monkeypatch,
                                                                   capsys):
  from cgail_jax.host import expert_run
  signal_at_the_check_of_chunk(monkeypatch, signal.SIGTERM, 1)
  out, saved = tmp_path / "run", tmp_path / "expert"
  args = expert_run.Args(env="pointmass", chunks=3, total_steps=3 * 640, eval_episodes=2,
                         out=out, save_expert=saved)
  assert cli.guarded(lambda: expert_run.main(args)) == 143
  last = capsys.readouterr().err.strip().splitlines()[-1]
  command = interrupts.script_command(ROOT / "experiments" / "train_expert.py", "--resume",
                                     out, "--save-expert", saved)
  assert command[1] in ("experiments/train_expert.py", str(ROOT / "experiments" /
                                                           "train_expert.py"))
  assert last == ("SIGTERM: stopped after chunk 1, whose checkpoint is kept; resume with: "
                  + shlex.join(command))
  assert json.loads((saved / "expert.json").read_text())["chunks"] == 1  # saved all the same


def test_a_task_killed_mid_way_keeps_the_programs_it_finished(tmp_path, monkeypatch):
  real_run, calls = reproduce.runner.run, []

  def run_then_die(config):
    calls.append(config.algo)
    if len(calls) == 2:
      raise KeyboardInterrupt  # as a timeout's kill would end the process
    return real_run(config)

  monkeypatch.setattr(reproduce.runner, "run", run_then_die)
  args = tiny(tmp_path, methods=("bc", "dagger"))  # the tree's BC run: one compile
  with pytest.raises(KeyboardInterrupt):
    reproduce.reproduce(args, command="pytest")
  task_dir = args.results / TASK
  run = read_json(task_dir / "run.json")
  assert calls == ["bc", "dagger"] and run["complete"] is False
  assert list(run["programs"]) == ["bc"]
  assert {d.name for d in task_dir.iterdir() if d.is_dir()} == {"bc"}
  assert len(read_json(task_dir / "bc" / "eval.json")["returns"]) == SEEDS
  assert "(incomplete" in report.render_report(report.load_results(args.results))
