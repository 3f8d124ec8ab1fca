"""Running mean and variance of observations (parallel Welford), kept on device, and the mean
over the entries a mask keeps (the finite env steps, ``envs.nonfinite``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

OBS_CLIP = 10.0  # normalised observations' default clip, +-10 std (brax's PPO: none)


@struct.dataclass
class RunningStats:
  mean: jnp.ndarray   # float32 [D]
  var: jnp.ndarray    # float32 [D], population variance
  count: jnp.ndarray  # float32 [], samples seen (starts at a tiny epsilon)

  @classmethod
  def create(cls, size: int) -> "RunningStats":
    # float32, not weakly typed: a chunk hands its state back strongly typed (scan_steps),
    # and a state that went in otherwise would compile the program again
    return cls(jnp.zeros(size), jnp.ones(size), jnp.asarray(1e-4, jnp.float32))

  def update(self, batch) -> "RunningStats":
    """Merges a batch float32 [..., D] into the statistics (Chan et al. 1979)."""
    batch = batch.reshape(-1, batch.shape[-1])
    n = batch.shape[0]
    b_mean = batch.mean(0)
    b_var = batch.var(0)
    total = self.count + n
    delta = b_mean - self.mean
    mean = self.mean + delta * n / total
    m2 = self.var * self.count + b_var * n + delta**2 * self.count * n / total
    return RunningStats(mean, m2 / total, total)

  def normalize(self, x, clip: float | None = OBS_CLIP):
    """(x - mean) / std, clipped to [-clip, clip] (None: not clipped, as brax's PPO);
    x float32 [..., D]."""
    z = (x - self.mean) / jnp.sqrt(self.var + 1e-8)
    return z if clip is None else jnp.clip(z, -clip, clip)


def kept_rows(where):
  """The row each of ``where``'s rows (bool [N]) is read from, int32 [N]: its own where
  True, else one of the True rows (spread over them in turn), so a batch gathered by it
  holds only kept rows, some twice. All True: 0 .. N - 1. None True: rows of no meaning."""
  n = where.shape[0]
  own = jnp.arange(n)
  kept_first = jnp.argsort(jnp.logical_not(where), stable=True)
  num_kept = jnp.maximum(jnp.sum(where), 1)
  return jnp.where(where, own, kept_first[own % num_kept])


def masked_mean(x, where=None):
  """``jnp.mean(x)`` (float32 [], x of any shape) over the entries ``where`` keeps (bool, x's
  shape; None: all), 0 when it keeps none: a NaN would read as the learner's divergence.
  Entries left out must be finite (their gradient is 0, times their own)."""
  if where is None:
    return jnp.mean(x)
  kept = jnp.sum(where, dtype=jnp.float32)
  masked = jnp.sum(x, where=where, dtype=jnp.float32) / jnp.maximum(kept, 1.0)
  return exact_if_all(where, jnp.mean(x), masked)


def masked_std(x, where=None):
  """``jnp.std(x)`` over the entries ``where`` keeps (``masked_mean``'s rules)."""
  if where is None:
    return jnp.std(x)
  spread = jnp.sqrt(masked_mean(jnp.square(x - masked_mean(x, where)), where))
  return exact_if_all(where, jnp.std(x), spread)


def exact_if_all(where, plain, masked):
  """``plain`` (computed over every entry) where ``where`` keeps them all, else ``masked``:
  a masked reduction sums in another order, and a run whose env steps are all finite
  computes bit for bit what it did before masks (its metrics.csv unchanged)."""
  every = jnp.all(where)
  return jax.tree.map(lambda p, m: jnp.where(every, p, m), plain, masked)
