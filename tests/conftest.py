"""Shared test settings: CPU, quiet logs, compilation cached, the repository importable."""

import atexit
import gc
import os
import shutil
import tempfile
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")
# The tests are dominated by XLA compilation, not by running: compile with the CPU
# backend's cheap pipeline (set before jax is imported anywhere), without the fusion
# emitters (MJX steps compiled faster without them in a one-off check on the 2-core CPU,
# 2026-12-17; not a benchmarks/results measurement).
os.environ.setdefault("XLA_FLAGS", "--xla_backend_optimization_level=0 "
                      "--xla_llvm_disable_expensive_passes=true "
                      "--xla_cpu_use_fusion_emitters=false")
# Tests that compare two runs of one configuration (resumed vs uninterrupted, a repeated
# command, the same small run in two files) compile the same program again. XLA's
# persistent cache serves the repeat: one directory for the session, made by the first
# process that loads this file (pytest's controller, before it starts the xdist workers,
# which inherit it through the environment) and removed by that process at exit. Source
# locations are kept out of the programs, or each call site would be a program of its own.
if "CGAIL_TEST_XLA_CACHE" not in os.environ:
  os.environ["CGAIL_TEST_XLA_CACHE"] = tempfile.mkdtemp(prefix="cgail-jax-test-xla-")
  atexit.register(shutil.rmtree, os.environ["CGAIL_TEST_XLA_CACHE"], ignore_errors=True)
os.environ["JAX_COMPILATION_CACHE_DIR"] = os.environ["CGAIL_TEST_XLA_CACHE"]
# The scripts' own cache (compile_cache.py, on by default) goes there too, never to the
# user's ~/.cache.
os.environ["CGAIL_JAX_CACHE_DIR"] = os.environ["CGAIL_TEST_XLA_CACHE"]
os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0.5"
os.environ["JAX_TRACEBACK_IN_LOCATIONS_LIMIT"] = "0"
ROOT = Path(__file__).resolve().parent.parent


# Test files slowest first, by their times in a two-worker run of the suite:
# with two workers taking one file at a time, a slow file sent last keeps one core busy
# after the other has finished. Files not named run after these.
SLOWEST_FIRST = ("test_envs.py", "test_faults.py", "test_sharding.py", "test_user_task.py",
                 "test_runner_pointmass.py", "test_ppo_learning.py",
                 "test_generator_control.py", "test_reproduce.py", "test_nonfinite.py",
                 "test_adversarial.py", "test_baselines.py", "test_ingredients.py",
                 "test_dynamics.py", "test_max_seconds.py", "test_tanh_policy.py",
                 "test_generator_report.py", "test_expert_vs_brax.py", "test_render.py",
                 "test_discriminator.py", "test_eval_points.py", "test_loop.py",
                 "test_report.py", "test_networks.py", "test_diagnostics.py",
                 "test_curves.py")


def pytest_collection_modifyitems(items):
  rank = {name: i for i, name in enumerate(SLOWEST_FIRST)}
  items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable within a file


def pytest_collection_finish(session):
  # Tracing makes many short-lived objects, and each full collection walks every object
  # that collecting the suite imported: freeze those and collect less often.
  gc.collect()
  gc.freeze()
  gc.set_threshold(50_000, 20, 100)


def linear_bc_coefficients(state):
  """(W, b) of a BC policy with a linear mean (``policy_hidden=()``) in raw observations.

  mean = ((x - mu) / s) @ K + c  =>  W = (K / s[:, None]).T, b = c - (mu / s) @ K;
  float64 [act, obs] and [act]."""
  import numpy as np
  p = state.params["params"]
  kernel = np.asarray(p["MLP_0"]["Dense_0"]["kernel"], np.float64)
  bias = np.asarray(p["MLP_0"]["Dense_0"]["bias"], np.float64)
  mu = np.asarray(state.obs_stats.mean, np.float64)
  s = np.sqrt(np.asarray(state.obs_stats.var, np.float64) + 1e-8)
  return (kernel / s[:, None]).T, bias - (mu / s) @ kernel
