#!/usr/bin/env bash
# Runs experiments/reproduce.py for several tasks side by side on one GPU.
#   bash experiments/paper/reproduce_tasks.sh SECONDS OUT_DIR TASK [TASK ...] [-- REPRODUCE_FLAGS]
# Each task is its own process (their compilations, on the host's cores, overlap the
# others' training on the card), writing results/<task>/ and the log OUT_DIR/<task>.log.
# SECONDS bounds each process: it is killed SECONDS after its start, so pass
# --deadline-seconds (a little below SECONDS) in REPRODUCE_FLAGS to have the programs stop
# themselves in time and write their results. The exit status is 1 if any task failed.
#   bash experiments/paper/reproduce_tasks.sh 560 logs ant hopper swimmer -- --total-steps 3000000 \
#     --num-envs 256 --deadline-seconds 520
# Five tasks side by side run far slower than one alone: each program's evaluation after a
# chunk steps a few hundred envs, latency-bound, and five processes time-slice the card
# (the five-task run's logs, in git history at 0ecda32: results/logs/2026-12-14-h100-five-tasks/;
# its Swimmer and Hopper rows in results/table1/README.md, in git history at 18cefba:
# git show 18cefba:results/table1/README.md). Prefer one task, or two, per device command.
set -u
if [ $# -lt 3 ]; then
  echo "usage: bash experiments/paper/reproduce_tasks.sh SECONDS OUT_DIR TASK [TASK ...] [-- FLAGS]" >&2
  exit 2
fi
seconds=$1 out=$2
shift 2
case $seconds in
  *[!0-9]*|0) echo "error: SECONDS must be a positive integer, got '$seconds'" >&2; exit 2;;
esac
tasks=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do tasks+=("$1"); shift; done
[ $# -gt 0 ] && shift  # the --
if [ ${#tasks[@]} -eq 0 ]; then echo "error: no TASK given" >&2; exit 2; fi
mkdir -p "$out"
export XLA_PYTHON_CLIENT_PREALLOCATE=false  # several processes share the card's memory
pids=()
for task in "${tasks[@]}"; do
  timeout "$seconds" python3 experiments/reproduce.py --env "$task" "$@" \
    >"$out/$task.log" 2>&1 &
  pids+=($!)
done
status=0
for i in "${!pids[@]}"; do
  if ! wait "${pids[$i]}"; then
    echo "error: ${tasks[$i]} failed (see $out/${tasks[$i]}.log)" >&2; status=1
  fi
done
for task in "${tasks[@]}"; do tail -n 12 "$out/$task.log"; done
exit $status
