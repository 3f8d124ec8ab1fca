"""Imitation baselines: behavioural cloning and DAgger, on PPO's policy network."""

from cgail_jax.baselines.bc import (BC, BCConfig, BCHParams, BCState, bc_loss,
                                    demo_obs_stats, kernel_l2, warm_start)
from cgail_jax.baselines.dagger import (Buffer, DAgger, DAggerConfig, DAggerHParams,
                                        DAggerState)

__all__ = [
    "BC", "BCConfig", "BCHParams", "BCState", "Buffer", "DAgger", "DAggerConfig",
    "DAggerHParams", "DAggerState", "bc_loss", "demo_obs_stats", "kernel_l2",
    "warm_start",
]
