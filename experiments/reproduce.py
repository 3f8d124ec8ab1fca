"""Table 1 for one task: C-GAIL (k = 0.1, 1, 10) and GAIL (k = 0) in one vmapped program,
the same warm-started from BC in another, AIRL, BC and DAgger, 5 seeds each, written to
results/table1/<task>/ for experiments/report.py.

  python experiments/reproduce.py --env hopper
  python experiments/reproduce.py --env hopper --methods cgail gail --max-seconds 3000
  python experiments/reproduce.py --env ant --methods gail_warm cgail_warm
  python experiments/reproduce.py --env pointmass --seeds 2 --total-steps 20000 --force

experiments/paper/programs.py says where the defaults come from, paper/reproduce.py what is written.
"""

import shlex
import sys

from cgail_jax.host import cli
from paper import reproduce

if __name__ == "__main__":
  command = shlex.join(["python", *sys.argv])
  sys.exit(cli.guarded(lambda: reproduce.reproduce(
      cli.parse(reproduce.Args, __doc__), command)))
