"""Spreading runs over devices with ``jax.sharding``: no scheduler of our own.

A sweep of R runs (k x seeds, the leading axis of every state leaf) is laid out over a
1-D ``Mesh`` of G devices along that axis (``NamedSharding(mesh, P("runs"))``); R is padded
to a multiple of G with copies of the last run, whose results are dropped. The runs share
nothing, so XLA partitions the vmapped program without communication.

A single run on G > 1 devices instead splits its environment batch (axis 1 of the env
state) over the devices; the PPO and discriminator losses are means over the whole batch,
so XLA inserts the all-reduce that averages the gradients.

The same code runs unchanged on one device. Several hosts: after
``jax.distributed.initialize()`` on every host (it reads the cluster from the environment on
SLURM/TPU, or takes ``coordinator_address``, ``num_processes`` and ``process_id``),
``jax.devices()`` lists every host's devices and ``make_mesh`` spans them, but the runner's
host loop is single-host: it reads evaluations and metrics with ``np.asarray``, which needs
every shard addressable from one process (``multihost_utils.process_allgather`` would
gather them), and every process would write the same run directory. Never run on more
than one host.
"""

from __future__ import annotations

import math

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

AXIS = "runs"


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
  """Lays a vmapped training state out over ``mesh``.

  Many runs: every leaf split along its run axis. One run: leaves under an ``env_state``
  field split along the environment axis (axis 1), everything else replicated.
  """
  if num_runs > 1 or mesh.size == 1:
    return put(state, over_runs(mesh))

  def place(path, leaf):
    in_env = any(getattr(k, "name", None) == "env_state" for k in path)
    if in_env and np.ndim(leaf) >= 2 and leaf.shape[1] % mesh.size == 0:
      return jax.device_put(leaf, over_envs(mesh))
    return jax.device_put(leaf, replicated(mesh))

  return jax.tree_util.tree_map_with_path(place, state)
