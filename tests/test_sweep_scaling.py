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


def test_saving_again_on_the_same_card_replaces_the_files_under_one_name(tmp_path, monkeypatch):
  import json
  import common
  monkeypatch.setattr(common, "RESULTS", tmp_path)
  first = common.save_results("probe_hopper", "Probe", "| a |\n", {"n": 1}, "python probe.py",
                              made_on=("2026-12-14", "NVIDIA H100 80GB HBM3", 1))
  second = common.save_results("probe_hopper", "Probe", "| b |\n", {"n": 2}, "python probe.py",
                               made_on=("2026-12-15", "NVIDIA H100 80GB HBM3", 1))
  assert first == second == tmp_path / "probe_hopper-h100.md"
  assert sorted(p.name for p in tmp_path.iterdir()) == ["probe_hopper-h100.json",
                                                         "probe_hopper-h100.md"]
  assert "| b |" in second.read_text() and "Date: 2026-12-15." in second.read_text()
  assert json.loads(second.with_suffix(".json").read_text())["n"] == 2
  other = common.save_results("probe_hopper", "Probe", "| c |\n", {}, "python probe.py",
                              made_on=("2026-12-15", "NVIDIA H200+NVIDIA H100 80GB HBM3", 2))
  assert other.name == "probe_hopper-h200+h100.md"


def test_a_card_is_named_by_its_model_without_vendor_or_memory():
  import common
  assert [common.card_name(d) for d in ("NVIDIA H100 80GB HBM3", "NVIDIA H200", "cpu",
                                        "NVIDIA GeForce RTX 4090")] == [
      "h100", "h200", "cpu", "geforce_rtx_4090"]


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
