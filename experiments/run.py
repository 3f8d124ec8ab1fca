"""Trains GAIL, controlled GAIL, AIRL, BC or DAgger on a task's shipped demonstrations.

  python experiments/run.py --env ant --k 10                  # controlled GAIL, k = 10
  python experiments/run.py --env hopper --algo gail --seeds 5
  python experiments/run.py --env hopper --k 0.1,1,10 --seeds 5   # 15 runs, one program
  python experiments/run.py --env hopper --preset smoke       # the whole path on a CPU
  python experiments/run.py --env playground:CheetahRun      # MuJoCo Playground's (its demos first)
  python experiments/run.py --env my_envs:make --preset smoke   # your own env (docs/usage.md)
  python experiments/run.py --resume runs/hopper-cgail-...
"""

import sys

from cgail_jax.host import cli, runner
from cgail_jax.host.config import RunConfig

if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: runner.run(cli.parse(RunConfig, __doc__))))
