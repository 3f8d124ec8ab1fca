"""What code below the host loop needs to know about a run spread over several processes
(``--distributed``): which process writes files, and a pytree's whole value on each.
``host.sharding`` lays the runs out over the processes' devices.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.experimental import multihost_utils


def is_main() -> bool:
  """Whether this process writes files and prints results (process 0; the only one on a
  single host)."""
  return jax.process_index() == 0


def to_host(tree):
  """Every leaf as a numpy array holding its whole (global) value, on every process:
  ``jax.device_get`` on one host; arrays spread over several hosts are all-gathered, which
  every process must reach with the same tree."""
  if jax.process_count() == 1:
    return jax.device_get(tree)

  def gather(x):
    if isinstance(x, jax.Array) and not x.is_fully_addressable:
      return np.asarray(multihost_utils.process_allgather(x, tiled=True))
    return jax.device_get(x)

  return jax.tree.map(gather, tree)
