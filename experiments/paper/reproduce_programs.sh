#!/usr/bin/env bash
# Runs experiments/reproduce.py programs side by side on one GPU, one process per
# TASK:METHOD[,METHOD...] (e.g. ant:cgail,gail ant:airl), each writing its own tree
# OUT/r_<task>_<methods>/<task>/, run directories OUT/runs/<task>_<methods>/ and log
# OUT/logs/<task>_<methods>.log, so two programs of one task never share a folder. Merge a
# task's trees afterwards: python experiments/merge_results.py --into <tree>/<task>
# --source OUT/r_<task>_airl/<task> --programs airl.
#   bash experiments/paper/reproduce_programs.sh SECONDS OUT SPEC [SPEC ...] [-- REPRODUCE_FLAGS]
# SECONDS bounds each process (killed SECONDS after its start); pass --deadline-seconds a
# little below it in REPRODUCE_FLAGS so the programs stop themselves and write their trees.
# Do not pass --methods, --results or --runs-dir: the specs and OUT set them.
#   bash experiments/paper/reproduce_programs.sh 570 out ant:cgail,gail ant:airl -- \
#     --total-steps 3000000 --num-envs 256 --chunks 10 --eval-episodes 32 --deadline-seconds 540
# Why per program (results/table1/policy_min_std/README.md, 2026-12-15): one H200 ran Ant's
# C-GAIL/GAIL, Ant's AIRL and Walker2d's AIRL side by side in 217, 201 and 308 s, every chunk;
# reproduce_tasks.sh's one process per task runs a task's programs one after another.
set -u
usage="usage: bash experiments/paper/reproduce_programs.sh SECONDS OUT TASK:METHOD[,METHOD...] ... [-- FLAGS]"
if [ $# -lt 3 ]; then echo "$usage" >&2; exit 2; fi
seconds=$1 out=$2
shift 2
case $seconds in
  *[!0-9]*|0) echo "error: SECONDS must be a positive integer, got '$seconds'" >&2; exit 2;;
esac
specs=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do specs+=("$1"); shift; done
[ $# -gt 0 ] && shift  # the --
if [ ${#specs[@]} -eq 0 ]; then echo "error: no TASK:METHODS given" >&2; exit 2; fi
for flag in "$@"; do
  case $flag in
    --methods|--methods=*|--results|--results=*|--runs-dir|--runs-dir=*)
      echo "error: $flag: the specs and OUT set it; drop it from the flags" >&2; exit 2;;
  esac
done
names=()
for spec in "${specs[@]}"; do
  case $spec in
    *:*) ;;
    *) echo "error: '$spec' is not TASK:METHOD[,METHOD...]" >&2; exit 2;;
  esac
  task=${spec%%:*} methods=${spec#*:}
  if [ -z "$task" ] || [ -z "$methods" ]; then
    echo "error: '$spec' is not TASK:METHOD[,METHOD...]" >&2; exit 2
  fi
  name=${task}_${methods//,/_}
  for seen in "${names[@]+"${names[@]}"}"; do
    if [ "$seen" = "$name" ]; then echo "error: '$spec' given twice" >&2; exit 2; fi
  done
  names+=("$name")
done
mkdir -p "$out/logs"
export XLA_PYTHON_CLIENT_PREALLOCATE=false  # several processes share the card's memory
# one job for the report's device time: side by side, the processes' seconds overlap
export CGAIL_JOB=${CGAIL_JOB:-programs-$(date -u +%Y-%m-%dT%H:%M:%SZ)-$$}
pids=()
start=$(date +%s)
for i in "${!specs[@]}"; do
  spec=${specs[$i]} name=${names[$i]}
  task=${spec%%:*} methods=${spec#*:}
  # shellcheck disable=SC2086  # the methods split on purpose
  timeout "$seconds" python3 experiments/reproduce.py --env "$task" "$@" \
    --methods ${methods//,/ } --results "$out/r_$name" --runs-dir "$out/runs/$name" \
    >"$out/logs/$name.log" 2>&1 &
  pids+=($!)
done
status=0
for i in "${!pids[@]}"; do
  if wait "${pids[$i]}"; then
    echo "${names[$i]}: done at $(( $(date +%s) - start )) s"
  else
    echo "error: ${names[$i]} failed at $(( $(date +%s) - start )) s (see $out/logs/${names[$i]}.log)" >&2
    status=1
  fi
done
for name in "${names[@]}"; do echo "== $name"; tail -n 6 "$out/logs/$name.log"; done
exit $status
