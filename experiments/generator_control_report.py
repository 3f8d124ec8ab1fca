"""Discriminator-only controlled GAIL (alpha = 0) against the fully controlled one (issue 8),
5 seeds in one vmapped program, written to results/control_theory/generator_control/<task>.{md,json}.

  python experiments/generator_control_report.py --env hopper --alpha 0,-0.1
  python experiments/generator_control_report.py --env pointmass --seeds 2 --total-steps 8000 \
      --num-envs 16 --chunks 5 --density-steps 100 --results /tmp/gc --runs-dir /tmp/gc-runs

experiments/paper/generator_report.py says what is measured.
"""

import shlex
import sys

from cgail_jax.host import cli
from paper import generator_report

if __name__ == "__main__":
  command = shlex.join(["python", *sys.argv])
  sys.exit(cli.guarded(lambda: generator_report.compare(
      cli.parse(generator_report.Args, __doc__), command)))
