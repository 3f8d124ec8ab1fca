"""checkpoint.save_pytree / restore_pytree: a round trip keeps every leaf, a static field
that prints its memory address (as MJX's Contact does) still restores in a new process's
template, and a differently shaped tree is refused by name."""

import dataclasses

import jax
import numpy as np
import pytest

from cgail_jax import checkpoint


class Opaque:
  """Static data whose repr is the default ``<... object at 0x...>``."""

  def __eq__(self, other):
    return isinstance(other, Opaque)

  def __hash__(self):
    return 0


@jax.tree_util.register_dataclass
@dataclasses.dataclass
class Node:
  x: jax.Array
  static: Opaque = dataclasses.field(metadata=dict(static=True))


def test_round_trip_with_an_address_in_the_structure(tmp_path):
  tree = {"a": np.arange(3, dtype=np.float32), "node": Node(np.ones((2, 2), np.int32), Opaque()),
          "empty": np.zeros((0, 4), np.float32)}
  checkpoint.save_pytree(tmp_path / "ckpt", tree)
  assert " at 0x" in str(jax.tree.structure(tree))  # the repr the structure would carry
  template = {"a": np.zeros(3, np.float32), "node": Node(np.zeros((2, 2), np.int32), Opaque()),
              "empty": np.zeros((0, 4), np.float32)}
  back = checkpoint.restore_pytree(tmp_path / "ckpt", template)
  np.testing.assert_array_equal(back["a"], tree["a"])
  np.testing.assert_array_equal(back["node"].x, tree["node"].x)
  assert back["empty"].shape == (0, 4)
  with pytest.raises(checkpoint.CheckpointError, match="differently structured"):
    checkpoint.restore_pytree(tmp_path / "ckpt", {"a": template["a"]})
