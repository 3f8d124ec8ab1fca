"""benchmarks/sweep_scaling.py: the device counts it measures by default, and user errors as
one ``error:`` line with exit 2, before any device is measured. (The timed path itself is the
benchmark's CPU smoke in its docstring: it compiles one program per device count.)"""

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "benchmarks" / "sweep_scaling.py"


def load_script():
  spec = importlib.util.spec_from_file_location("sweep_scaling", SCRIPT)
  module = importlib.util.module_from_spec(spec)
  sys.modules[spec.name] = module  # dataclasses look their module up while building Args
  spec.loader.exec_module(module)
  return module


def test_default_device_counts_are_powers_of_two_then_the_total():
  counts = load_script().device_counts
  assert counts(None, 1) == [1]
  assert counts(None, 4) == [1, 2, 4]
  assert counts(None, 6) == [1, 2, 4, 6]
  assert counts(None, 8) == [1, 2, 4, 8]
  assert counts("4,1,4", 4) == [1, 4]
  for text in ("1,8", "0", "1,x", ","):
    with pytest.raises(ValueError):
      counts(text, 4)


def test_a_bad_flag_is_one_error_line_and_exit_2_in_process(capsys):
  from cgail_jax.host import cli
  script = load_script()
  for args, message in ((script.Args(task="nope"), "error: unknown task 'nope'"),
                        (script.Args(task="pointmass", runs=0), "error: --runs must be >= 1"),
                        (script.Args(task="pointmass", sweep_envs=3), "error: --sweep-envs 3")):
    assert cli.guarded(lambda: script.main(args)) == 2
    out, err = capsys.readouterr()
    assert err.startswith(message) and err.count("\n") == 1 and not out, (out, err)


def test_more_devices_than_jax_sees_exits_2_before_any_is_measured(capsys):
  # The count comes from the child process the script asks; this one's, like the tests',
  # sees one CPU device.
  from cgail_jax.host import cli
  script = load_script()
  args = script.Args(task="pointmass", device_counts="1,2", save=False)
  assert cli.guarded(lambda: script.main(args)) == 2
  out, err = capsys.readouterr()
  assert err.splitlines() == ["error: --device-counts 1,2: 2 devices asked for, JAX sees 1 "
                              "device(s)"]
  assert "RESULT" not in out


def test_saving_twice_on_one_day_and_device_keeps_the_first_files(tmp_path, monkeypatch):
  import common
  monkeypatch.setattr(common, "RESULTS", tmp_path)
  first = common.save_results("probe", "Probe", "| a |\n", {"n": 1}, "python probe.py")
  second = common.save_results("probe", "Probe", "| b |\n", {"n": 2}, "python probe.py")
  assert first != second and second.name == first.name.replace(".md", "-2.md")
  assert "| a |" in first.read_text() and "| b |" in second.read_text()
  assert '"n": 1' in first.with_suffix(".json").read_text()
  assert '"n": 2' in second.with_suffix(".json").read_text()


def test_a_results_file_says_a_matmul_precision_the_user_set(tmp_path, monkeypatch):
  import json
  import common
  import jax
  monkeypatch.setattr(common, "RESULTS", tmp_path)
  plain = common.save_results("probe", "Probe", "| a |\n", {}, "python probe.py")
  assert "precision" not in plain.read_text()
  with jax.default_matmul_precision("highest"):
    told = common.save_results("probe", "Probe", "| a |\n", {}, "python probe.py")
  assert ", matmul precision highest. jax" in told.read_text()
  assert json.loads(told.with_suffix(".json").read_text())["matmul_precision"] == "highest"
