#!/usr/bin/env bash
# One GPU job of the imitation-recipe work, every program side by side on one card:
#   bash benchmarks/recipe_job.sh SECONDS OUT [PLAN]
# PLAN d (default): run.py's default recipe on each of the five tasks (k = 0, 0.1, 1, 10 x
#   5 seeds), five processes: the scores of issue 41's command (its wall time alone on the
#   card is another job's).
# PLAN a: Ant's expert retrained with brax's PPO choices, then rolled out into 64 demos,
#   and searches around the new defaults (the BC warm start: docs/recipes.md): the
#   generator's step on Ant, HalfCheetah and Walker2d, HalfCheetah with BC's input
#   statistics kept; on Walker2d and Ant a gradient penalty (0 or 10), on Walker2d the
#   discriminator's step, and the penalty on 128 demos rolled out first from its expert.
# PLAN s: plan a's Ant expert and three of its searches, four processes for a shorter job.
# PLAN b: Ant's default and its generator's step on the demos PLAN a made (OUT_A/demos,
#   passed as DEMOS=dir).
# SECONDS bounds each program (compilation included; each stops before a chunk that would
# pass it; an expert's training gets 90 s less, for its demos); logs, run files, experts,
# demos and the search tables are written under OUT.
set -u
if [ $# -lt 2 ] || [ $# -gt 3 ] || ! [[ $1 =~ ^[1-9][0-9]*$ ]] || ! [[ ${3:-d} =~ ^[asbd]$ ]]; then
  echo "usage: bash benchmarks/recipe_job.sh SECONDS OUT [d|a|s|b]" >&2
  exit 2
fi
seconds=$1 out=$2 plan=${3:-d}
mkdir -p "$out" || exit 2
out=$(cd "$out" && pwd)
cd "$(dirname "$0")/.."
share=0.1  # of the card's memory a process takes; plan d runs five 20-run programs
[ "$plan" = d ] && share=0.18
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_MEM_FRACTION=${XLA_PYTHON_CLIENT_MEM_FRACTION:-$share}
start=$SECONDS
log() { echo "$1: exit $2 at $((SECONDS - start)) s" >> "$out/job.txt"; }
search() {  # task tag ppo static grid [recipe_search's other flags]; 256 envs a run
  local task=$1 tag=$2 ppo=$3 static=$4 grid=$5
  shift 5
  timeout $((seconds + 30)) python benchmarks/recipe_search.py --env "$task" --tag "$tag" \
    --ppo "$ppo" --static "$static" --grid "$grid" --k 0,10 --seeds 2 \
    --total-steps 10000000 --chunks 20 --eval-episodes 32 --max-seconds "$seconds" "$@" \
    > "$out/search_${task}_$tag.log" 2>&1
  log "search $task $tag" $?
}
default() {  # task [run.py's other flags]
  local task=$1
  shift
  timeout $((seconds + 30)) python experiments/run.py --env "$task" --k 0,0.1,1,10 --seeds 5 \
    --max-seconds "$seconds" --out "$out/run_$task" "$@" > "$out/run_$task.log" 2>&1
  log "run.py $task" $?
}
expert() {  # task ppo
  timeout $((seconds + 30)) python experiments/train_expert.py --env "$1" --ppo "$2" \
    --total-steps 80000000 --chunks 16 --eval-episodes 64 --max-seconds $((seconds - 90)) \
    --out "$out/expert_run_$1" --save-expert "$out/experts/$1" > "$out/expert_$1.log" 2>&1
  log "train_expert $1 $2" $?
  rollout "$1" "$out/expert_$1.log" --env "$1" --expert-dir "$out/experts/$1" --episodes 64 \
    --out "$out/demos/$1.npz"
}
rollout() {  # name log [make_demos flags]: demos within 90 s, appended to log
  local name=$1 logfile=$2
  shift 2
  timeout 90 python experiments/make_demos.py "$@" >> "$logfile" 2>&1
  log "make_demos $name" $?
}
lr="learning_rate=3e-4,1e-4" gp="grad_penalty=0,10" ant_lr="learning_rate=3e-4,1e-4,3e-5" walker_lr="learning_rate=3e-5,1e-5"
if [ "$plan" = d ]; then
  for task in ant halfcheetah hopper swimmer walker2d; do default "$task" & done
elif [ "$plan" = a ]; then
  expert ant brax &
  search ant lr recipe "" "$ant_lr" &
  search halfcheetah lr recipe "" "$lr" &
  search halfcheetah bc_stats recipe normalize_observations=false "" &
  search walker2d lr recipe "" "$walker_lr" &
  search walker2d dlr recipe "" "disc_learning_rate=3e-4,1e-4" &
  search walker2d gp recipe gradient_penalty=true "$gp" &
  search ant gp recipe gradient_penalty=true "$gp" &
  (rollout "walker2d 128" "$out/demos_walker2d_128.log" --env walker2d --solver tuned \
     --episodes 128 --out "$out/demos/walker2d_128.npz"
   seconds=$((seconds - 90))  # the rollout's 90 s come out of this search's bound
   search walker2d gp_demos128 recipe gradient_penalty=true "$gp" \
     --demos "$out/demos/walker2d_128.npz") &
elif [ "$plan" = s ]; then
  expert ant brax &
  search ant lr recipe "" "$ant_lr" &
  search halfcheetah lr recipe "" "$lr" &
  search walker2d lr recipe "" "$walker_lr" &
else
  demos=${DEMOS:?PLAN b needs DEMOS=the directory of PLAN a\'s demos}
  default ant --demos "$demos/ant.npz" &
  search ant lr_new recipe "" "$lr" --demos "$demos/ant.npz" &
fi
wait
cp benchmarks/results/recipe_search_* "$out/" 2>/dev/null
cat "$out/job.txt"
