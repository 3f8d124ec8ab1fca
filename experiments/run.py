"""Trains GAIL, controlled GAIL, AIRL, BC or DAgger on a task's shipped demonstrations.

  python experiments/run.py --env ant --k 10                  # controlled GAIL, k = 10
  python experiments/run.py --env hopper --algo gail --seeds 5
  python experiments/run.py --env hopper --k 0.1,1,10 --seeds 5   # 15 runs, one program
  python experiments/run.py --env hopper --preset smoke       # the whole path on a CPU
  python experiments/run.py --resume runs/hopper-cgail-...
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import tyro  # noqa: E402

from cgail_jax import cli, runner  # noqa: E402
from cgail_jax.config import RunConfig  # noqa: E402

if __name__ == "__main__":
  sys.exit(cli.guarded(lambda: runner.run(tyro.cli(RunConfig, description=__doc__))))
