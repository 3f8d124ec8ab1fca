#!/usr/bin/env bash
# One device command of session 18's grid: reproduce.py programs side by side on one card,
# each its own process, Table 1's settings plus the std floor at the recipes' start.
#   bash run_grid.sh SECONDS DEADLINE OUT TASK:METHOD[,METHOD...] ...
# e.g. bash run_grid.sh 570 540 $OUT ant:cgail,gail ant:airl
# Each process is killed SECONDS after its start; DEADLINE is its --deadline-seconds.
# Trees: OUT/r_<task>_<methods>/<task>/, logs: OUT/logs/, run dirs: /tmp/grid_runs (not kept).
set -u
seconds=$1 deadline=$2 out=$3
shift 3
mkdir -p "$out/logs"
export XLA_PYTHON_CLIENT_PREALLOCATE=false
pids=() names=()
start=$(date +%s)
for spec in "$@"; do
  task=${spec%%:*} methods=${spec#*:}
  name=${task}_${methods//,/_}
  timeout "$seconds" python3 experiments/reproduce.py --env "$task" --methods ${methods//,/ } \
    --total-steps 3000000 --num-envs 256 --chunks 10 --eval-episodes 32 \
    --deadline-seconds "$deadline" --policy-min-std 0.2 --policy-init-std 0.6941 \
    --results "$out/r_$name" --runs-dir "/tmp/grid_runs/$name" --force \
    >"$out/logs/$name.log" 2>&1 &
  pids+=($!) names+=("$name")
done
for i in "${!pids[@]}"; do
  wait "${pids[$i]}"; rc=$?
  echo "${names[$i]}: exit $rc at $(( $(date +%s) - start )) s"
done
echo "command wall: $(( $(date +%s) - start )) s"
for n in "${names[@]}"; do echo "== $n"; tail -n 6 "$out/logs/$n.log"; done
