"""Spreading runs over devices with ``jax.sharding``: no scheduler of our own.

A sweep of R runs (k x seeds, the leading axis of every state leaf) is laid out over a
1-D ``Mesh`` of G devices along that axis (``NamedSharding(mesh, P("runs"))``); R is padded
to a multiple of G with copies of the last run, whose results are dropped. The runs share
nothing, so XLA partitions the vmapped program without communication.

A single run on G > 1 devices instead splits its environment batch (axis 1 of the env
state) over the devices; the PPO and discriminator losses are means over the whole batch,
so XLA inserts the all-reduce that averages the gradients.

The same code runs unchanged on one device, and on several hosts (``--distributed``:
``jax.distributed.initialize`` on every host before anything touches a device, through
``initialize``). Then ``jax.devices()`` lists every host's devices, the mesh spans them
and each process steps its own devices' share of the runs; the host loop reads a value
that spans hosts through ``to_host`` (``multihost_utils.process_allgather``, so every
process holds the same numbers and takes the same decisions), and only process 0 writes
the run directory (``is_main``; the others wait at ``sync``), so it must lie on a
filesystem every host sees for ``--resume``. Checked on this CPU with two processes of
two devices each (tests/test_sharding.py); never run on several machines.
"""

from __future__ import annotations

import math

import jax
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

# Below the host, so that the data layer's files can be written from any process: the
# host's code calls them sharding.is_main and sharding.to_host.
from cgail_jax.processes import is_main, to_host  # noqa: F401

AXIS = "runs"
_joined = False  # whether this process has joined a multi-host run (``initialize``)


def initialize(coordinator_address: str | None, num_processes: int | None,
               process_id: int | None) -> None:
  """Joins this process to a multi-host run (``jax.distributed.initialize``): on SLURM, Open
  MPI or a TPU pod it finds the cluster itself when the three are None; elsewhere every
  host passes the coordinator's ``host:port``, the process count and its own index. A
  process joins once: a second call (another run in the same process) does nothing."""
  global _joined
  if _joined:
    return
  given = [v is not None for v in (coordinator_address, num_processes, process_id)]
  if any(given) and not all(given):
    raise ValueError("--coordinator-address, --num-processes and --process-id go together "
                     "(or none of them, where JAX finds the cluster itself)")
  if num_processes is not None and not 0 <= process_id < num_processes:
    raise ValueError(f"--process-id {process_id}: must be in [0, {num_processes})")
  try:
    jax.distributed.initialize(coordinator_address=coordinator_address,
                               num_processes=num_processes, process_id=process_id)
  except ValueError as e:
    if any(given):
      raise
    raise ValueError(f"--distributed: JAX found no cluster here (SLURM, Open MPI, TPU); pass "
                     f"--coordinator-address, --num-processes and --process-id (jax: {e})"
                     ) from e
  _joined = True


def sync(name: str) -> None:
  """Every process waits here for the others (a no-op on a single host)."""
  if jax.process_count() > 1:
    multihost_utils.sync_global_devices(name)


def broadcast(value):
  """Process 0's ``value`` (a number or array) on every process."""
  if jax.process_count() == 1:
    return value
  return multihost_utils.broadcast_one_to_all(value)


def device_count(requested: int | None) -> int:
  """How many devices to use: all visible, or ``requested`` (checked)."""
  available = len(jax.devices())
  if requested is None:
    return available
  if requested < 1 or requested > available:
    raise ValueError(f"--devices {requested}: JAX sees {available} device(s)")
  return requested


def check_env_split(num_runs: int, num_envs: int, num_devices: int) -> None:
  """One run over several devices splits its environments: their count must divide."""
  if num_runs == 1 and num_devices > 1 and num_envs % num_devices:
    raise ValueError(f"one run over {num_devices} devices splits its environments: "
                     f"--num-envs {num_envs} must be a multiple of {num_devices}")


def make_mesh(num_devices: int) -> Mesh:
  return Mesh(np.asarray(jax.devices()[:num_devices]), (AXIS,))


def padded_runs(num_runs: int, num_devices: int) -> int:
  """The run count rounded up to a multiple of the device count (1 run stays 1)."""
  if num_runs == 1:
    return 1
  return math.ceil(num_runs / num_devices) * num_devices


def pad(items: list, target: int) -> list:
  """``items`` extended to ``target`` entries with copies of its last entry."""
  return items + [items[-1]] * (target - len(items))


def over_runs(mesh: Mesh) -> NamedSharding:
  """Leading axis (runs) split over the mesh."""
  return NamedSharding(mesh, P(AXIS))


def over_envs(mesh: Mesh) -> NamedSharding:
  """Axis 1 (a run's environments) split over the mesh."""
  return NamedSharding(mesh, P(None, AXIS))


def replicated(mesh: Mesh) -> NamedSharding:
  return NamedSharding(mesh, P())


def put(tree, sharding: NamedSharding):
  return jax.device_put(tree, sharding)


def place_state(state, mesh: Mesh, num_runs: int):
  """Lays a vmapped training state out over ``mesh`` (``state_layout``)."""
  return jax.device_put(state, state_layout(state, mesh, num_runs))


def state_layout(state, mesh: Mesh, num_runs: int):
  """The sharding of each leaf of a vmapped training state (arrays or their shapes).

  Many runs: every leaf split along its run axis. One run: leaves under an ``env_state``
  field split along the environment axis (axis 1), everything else replicated.
  """
  if num_runs > 1 or mesh.size == 1:
    return jax.tree.map(lambda _: over_runs(mesh), state)

  def place(path, leaf):
    in_env = any(getattr(k, "name", None) == "env_state" for k in path)
    if in_env and np.ndim(leaf) >= 2 and leaf.shape[1] % mesh.size == 0:
      return over_envs(mesh)
    return replicated(mesh)

  return jax.tree_util.tree_map_with_path(place, state)
