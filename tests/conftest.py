"""Shared test settings: CPU, quiet logs, the repository importable."""

import os
import sys
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")
# The tests are dominated by XLA compilation, not by running: compile with the CPU
# backend's cheap pipeline (set before jax is imported anywhere).
os.environ.setdefault("XLA_FLAGS", "--xla_backend_optimization_level=0 "
                      "--xla_llvm_disable_expensive_passes=true")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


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
