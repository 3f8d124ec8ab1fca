#!/usr/bin/env bash
# Trains experts for several tasks side by side on one GPU, then makes their demos.
#   bash experiments/train_experts.sh SECONDS OUT_DIR TASK [TASK ...]
# Each task: experiments/train_expert.py with --max-seconds SECONDS (the processes share the
# GPU, so each gets a part of it), the expert to data/experts/<task>, then
# experiments/make_demos.py. Logs go to OUT_DIR/<task>-{train,demos}.log. An existing
# data/experts/<task> or data/demos/<task>.npz is refused (FORCE=1 replaces them).
# TOTAL_STEPS=N overrides the recipes' step budgets (e.g. to let SECONDS be the limit);
# DEMOS=0 skips the demos (make them later, on any machine, with make_demos.py).
# Each run directory also holds its expert (runs/<task>-expert-<time>/expert). On a machine
# that gets a copy of the tree, bring those back, not data/experts/ (an untracked folder
# there can be dropped by the next copy) and not the checkpoints (Ant's: 47 MB each), e.g.
#   tar -czf experts.tgz --exclude=checkpoints runs/*-expert-* OUT_DIR
set -u
if [ $# -lt 3 ]; then
  echo "usage: bash experiments/train_experts.sh SECONDS OUT_DIR TASK [TASK ...]" >&2; exit 2
fi
seconds=$1 out=$2
shift 2
if [ "${FORCE:-0}" != 1 ]; then
  for task in "$@"; do
    for path in "data/experts/$task" "data/demos/$task.npz"; do
      if [ -e "$path" ]; then echo "error: $path exists (FORCE=1 replaces it)" >&2; exit 2; fi
    done
  done
fi
force=() steps=()
[ "${FORCE:-0}" = 1 ] && force=(--force)
if [ -n "${TOTAL_STEPS:-}" ]; then
  case $TOTAL_STEPS in
    *[!0-9]*|0) echo "error: TOTAL_STEPS must be a positive integer, got '$TOTAL_STEPS'" >&2; exit 2;;
  esac
  steps=(--total-steps "$TOTAL_STEPS")
fi
stamp=$(date +%Y%m%d-%H%M%S)
mkdir -p "$out"
pids=()
export XLA_PYTHON_CLIENT_PREALLOCATE=false  # several processes share the card's memory
for task in "$@"; do
  timeout $((seconds + 150)) python3 experiments/train_expert.py --env "$task" --chunks 20 \
    --eval-episodes 64 --max-seconds "$seconds" --out "runs/$task-expert-$stamp" "${force[@]}" "${steps[@]}" \
    --save-expert "data/experts/$task" >"$out/$task-train.log" 2>&1 &
  pids+=($!)
done
status=0
for pid in "${pids[@]}"; do wait "$pid" || status=1; done
pids=()
if [ "${DEMOS:-1}" = 0 ]; then
  for task in "$@"; do tail -n 4 "$out/$task-train.log"; done
  exit $status
fi
for task in "$@"; do
  timeout 240 python3 experiments/make_demos.py --env "$task" "${force[@]}" \
    >"$out/$task-demos.log" 2>&1 &
  pids+=($!)
done
for pid in "${pids[@]}"; do wait "$pid" || status=1; done
for task in "$@"; do tail -n 4 "$out/$task-train.log" "$out/$task-demos.log"; done
exit $status
