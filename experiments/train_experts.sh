#!/usr/bin/env bash
# Trains experts for several tasks side by side on one GPU, then makes their demos.
#   bash experiments/train_experts.sh SECONDS OUT_DIR TASK [TASK ...]
# Each task: experiments/train_expert.py with --max-seconds SECONDS (the processes share the
# GPU, so each gets a part of it), the expert to data/experts/<task>, then
# experiments/make_demos.py. Logs go to OUT_DIR/<task>-{train,demos}.log.
set -u
seconds=$1 out=$2
shift 2
mkdir -p "$out"
export XLA_PYTHON_CLIENT_PREALLOCATE=false  # several processes share the card's memory
for task in "$@"; do
  timeout $((seconds + 150)) python3 experiments/train_expert.py --env "$task" --chunks 20 \
    --eval-episodes 64 --max-seconds "$seconds" --out "runs/$task-expert" --force \
    --save-expert "data/experts/$task" >"$out/$task-train.log" 2>&1 &
done
wait
for task in "$@"; do
  timeout 240 python3 experiments/make_demos.py --env "$task" --force \
    >"$out/$task-demos.log" 2>&1 &
done
wait
for task in "$@"; do tail -n 4 "$out/$task-train.log" "$out/$task-demos.log"; done
