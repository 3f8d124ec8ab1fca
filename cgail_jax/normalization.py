"""Running mean and variance of observations (parallel Welford), kept on device."""

from __future__ import annotations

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
    return cls(jnp.zeros(size), jnp.ones(size), jnp.asarray(1e-4))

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
