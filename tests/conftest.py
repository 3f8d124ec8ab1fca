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
