"""The PPO generator: our own, one XLA program per iteration (see ``train.py``)."""

from cgail_jax.ppo.losses import gae, lookahead_advantages, ppo_loss
from cgail_jax.ppo.train import PPO, env_reward, episode_metrics
from cgail_jax.ppo.types import PPOConfig, PPOHParams, TrainState, Transition

__all__ = ["PPO", "PPOConfig", "PPOHParams", "TrainState", "Transition", "env_reward",
           "episode_metrics", "gae", "lookahead_advantages", "ppo_loss"]
