"""Trains a PPO expert for one task and saves its policy and observation normaliser.

  python experiments/train_expert.py --env hopper
  python experiments/train_expert.py --env hopper --save-expert data/experts/hopper
  python experiments/train_expert.py --env playground:CheetahRun   # recipe: halfcheetah's
  python experiments/train_expert.py --env my_envs:make --recipe-from walker2d
  python experiments/train_expert.py --env hopper --resume runs/experts/hopper-s0-...
"""

import sys

from cgail_jax.host import cli
from cgail_jax.host.expert_run import Args, build, main  # noqa: F401 (the script's API)

if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: main(cli.parse(Args, __doc__))))
