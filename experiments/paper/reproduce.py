"""Table 1 for one task: every method, several seeds, written as the tree ``report`` reads.

Programs (each one ``runner.run``, its k x seeds runs vmapped into one XLA program):

* ``cgail``: algo cgail with k = 0, 0.1, 1, 10. The k = 0 runs are GAIL, so GAIL and
  controlled GAIL share every hyper-parameter, key and compiled step except k (the paper:
  "the same settings as in GAIL");
* ``cgail_warm``: the same k and seeds warm-started from BC's policy (``gail_warm``,
  ``cgail_warm_k0.1`` ...; the task's warm recipe where it has one, ``programs.warm_start``),
  the rows a user would also pick; the report keeps them out of the paper's claims;
* ``airl`` (k = 0), ``bc`` and ``dagger`` (these two evaluated after a few chunks only,
  ``BASELINE_EVAL_POINTS``: Table 1 takes their final score).

Budgets and settings, and how they compare with imitation's: ``paper.programs``. The tree
is written by ``paper.task_tree``; ``paper.merge`` joins trees of one task. Their public
names are importable from here too.

Written (the layout ``paper.results_tree`` reads)::

    <results>/<task>/run.json      task, device, commit, command, wall_s, device_s, configs,
                                   complete (false while programs remain: the tree is
                                   rewritten after each program), collected, and per
                                   program the run's commits and devices (first and last
                                   session)
    <results>/<task>/reference.json  random and expert return mean/std (demo sidecar)
    <results>/<task>/<method>/eval.json, curves.csv   cgail_k0.1 cgail_k1 cgail_k10 gail
                                   airl bc dagger, cgail_warm_k0.1 ... gail_warm;
                                   eval.json has the commit, code_hash,
                                   data_hash and recipe_hash its run ran, and
                                   task_data_hash, the task's own files in that data
                                   (``row_hashes``; null, with hash_notes saying why,
                                   where not recorded)
    <results>/<task>/<program>-metrics.csv   the program's run's metrics.csv: every training
                                   scalar per chunk, the discriminator's also per run
                                   (runner.PER_RUN_METRICS)

The run directories go to ``<runs-dir>/<program>`` (default ``runs/reproduce/<task>``),
never inside ``<results>/<task>``, where every folder is read as a method. ``--collect``
trains nothing and writes the tree from those run directories as they stand, e.g. after
``experiments/run.py --resume`` continued them: each must be the program's run (env, algo,
k, seeds) with an eval.json of its last checkpoint; times are then summed over the runs'
sessions, and run.json's device and commit are the runs' (``collected_by`` names this one).
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

from cgail_jax.host import runner
from paper.merge import PROVENANCE_KEYS, merge_programs
from paper.programs import (BASELINE_EVAL_POINTS, CGAIL_KS, DEADLINE_MARGIN_S, METHODS,
                            PROGRAM_WEIGHTS, RUN_ORDER, Args, Method, Program, as_command,
                            check, plan, program_seconds, runs_dir, warm_start)
from paper.task_tree import (COLLECT_KEYS, COLLECTED_NOTE, DEVICE_S_NOTE, HASH_KEYS,
                             REFERENCE_KEYS, RUN_HASH_KEYS, collected_run, method_curves,
                             method_eval, metrics_name, reference, row_hashes, summary,
                             write_method, write_tree)


def reproduce(args: Args, command: str | None = None) -> Path:
  """Checks, runs every program, writes ``<results>/<env>/``; returns that directory.

  The tree is rewritten after each program (``run.json`` has ``"complete": false`` and
  lists the programs done until the last one ends), so a process killed mid-task loses
  only the program it was running. With ``args.collect`` nothing runs: every program's
  run directory is read (``collected_run``), then the tree is written once.
  """
  started = time.time()
  programs = plan(args)
  check(args, programs)
  ref = reference(args.env)
  done, run_evals, timing, used = [], {}, {}, {}
  ordered = sorted(programs, key=lambda p: RUN_ORDER.index(p.name))
  if args.collect:
    for p in ordered:
      used[p.name], run_evals[p.name], timing[p.name] = collected_run(p)
    task_dir, written, run = write_tree(args, ref, ordered, run_evals, timing, used, started,
                                        command, complete=True)
    print(summary(args.env, ref, written, run))
    return task_dir
  for i, p in enumerate(ordered):
    t0 = time.time()
    pending = tuple(q.name for q in ordered[i:])
    config = dataclasses.replace(
        p.config, max_seconds=program_seconds(args, t0 - started, p.name, pending))
    run_dir = runner.run(config)
    used[p.name] = config
    run_evals[p.name] = json.loads((run_dir / "eval.json").read_text())
    timing[p.name] = time.time() - t0
    done.append(p)
    task_dir, written, run = write_tree(args, ref, done, run_evals, timing, used, started,
                                        command, complete=len(done) == len(programs))
  print(summary(args.env, ref, written, run))
  return task_dir


__all__ = [
    "Args", "BASELINE_EVAL_POINTS", "CGAIL_KS", "COLLECTED_NOTE", "COLLECT_KEYS",
    "DEADLINE_MARGIN_S", "DEVICE_S_NOTE", "HASH_KEYS", "METHODS", "Method", "PROGRAM_WEIGHTS",
    "PROVENANCE_KEYS", "Program", "REFERENCE_KEYS", "RUN_HASH_KEYS", "RUN_ORDER", "as_command",
    "check", "collected_run", "merge_programs", "method_curves", "method_eval", "metrics_name", "plan",
    "program_seconds", "reference", "reproduce", "row_hashes", "runs_dir", "summary",
    "warm_start", "write_method", "write_tree",
]
