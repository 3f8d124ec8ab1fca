#!/usr/bin/env bash
# One GPU job of the imitation-recipe work, every program side by side on one card:
#   bash benchmarks/recipe_job.sh SECONDS OUT [PLAN]
# PLAN a (default): Ant's expert retrained with brax's PPO choices, then rolled out into 64
#   demos; run.py's default recipe on Hopper and Swimmer (k = 0, 0.1, 1, 10 x 5 seeds);
#   recipe searches at 256 envs on HalfCheetah, Ant and Walker2d: the generator with brax's
#   PPO choices (HalfCheetah's and Ant's experts needed them: docs/recipes.md), the policy
#   warm-started by BC, and Walker2d's discriminator step.
# PLAN s: plan a's Ant expert and three of its searches, four processes for a shorter job.
# PLAN d: run.py's default recipe on each of the five tasks, five processes.
# PLAN b: Ant's searches again on the demos PLAN a made (OUT_A/demos, passed as DEMOS=dir),
#   two other searches, and run.py's default recipe on Walker2d.
# SECONDS bounds each program (compilation included; each stops before a chunk that would
# pass it; an expert's training gets 90 s less, for its demos); logs, run files, experts,
# demos and the search tables are written under OUT.
set -u
if [ $# -lt 2 ] || [ $# -gt 3 ] || ! [[ $1 =~ ^[1-9][0-9]*$ ]] || ! [[ ${3:-a} =~ ^[asbd]$ ]]; then
  echo "usage: bash benchmarks/recipe_job.sh SECONDS OUT [a|s|b|d]" >&2
  exit 2
fi
seconds=$1 out=$2 plan=${3:-a}
mkdir -p "$out" || exit 2
out=$(cd "$out" && pwd)
cd "$(dirname "$0")/.."
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_MEM_FRACTION=${XLA_PYTHON_CLIENT_MEM_FRACTION:-0.1}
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
default() {  # task
  timeout $((seconds + 30)) python experiments/run.py --env "$1" --k 0,0.1,1,10 --seeds 5 \
    --max-seconds "$seconds" --out "$out/run_$1" > "$out/run_$1.log" 2>&1
  log "run.py $1" $?
}
expert() {  # task ppo
  timeout $((seconds + 30)) python experiments/train_expert.py --env "$1" --ppo "$2" \
    --total-steps 80000000 --chunks 16 --eval-episodes 64 --max-seconds $((seconds - 90)) \
    --out "$out/expert_run_$1" --save-expert "$out/experts/$1" > "$out/expert_$1.log" 2>&1
  log "train_expert $1 $2" $?
  timeout 90 python experiments/make_demos.py --env "$1" --expert-dir "$out/experts/$1" \
    --episodes 64 --out "$out/demos/$1.npz" >> "$out/expert_$1.log" 2>&1
  log "make_demos $1" $?
}
lr="learning_rate=3e-4,1e-4" dlr="disc_learning_rate=3e-4,1e-4"
bc=(--init-from-bc 100000)  # BC's own step count (recipes.BC)
fixed=normalize_observations=false  # the warm-started policy keeps BC's input statistics
if [ "$plan" = a ]; then
  expert ant brax &
  default hopper &
  default swimmer &
  search halfcheetah brax brax "" "$lr" &
  search halfcheetah bc recipe "" "$lr" "${bc[@]}" &
  search ant brax brax "" "$lr" &
  search ant bc_fixed recipe "$fixed" "policy_delay=0,10" "${bc[@]}" &
  search walker2d e256 recipe "" "$dlr" &
  search walker2d bc_fixed recipe "$fixed" "policy_delay=0,10" "${bc[@]}" &
elif [ "$plan" = d ]; then
  default ant &
  default halfcheetah &
  default hopper &
  default swimmer &
  default walker2d &
elif [ "$plan" = s ]; then
  expert ant brax &
  search halfcheetah bc recipe "" "$lr" "${bc[@]}" &
  search ant bc_fixed recipe "$fixed" "policy_delay=0,10" "${bc[@]}" &
  search walker2d bc_fixed recipe "$fixed" "policy_delay=0,10" "${bc[@]}" &
else
  demos=${DEMOS:?PLAN b needs DEMOS=the directory of PLAN a\'s demos}
  default walker2d &
  search ant brax_new brax "" "$lr" --demos "$demos/ant.npz" &
  search ant bc_fixed_new recipe "$fixed" "$lr" "${bc[@]}" --demos "$demos/ant.npz" &
  search walker2d rn_nr recipe "disc_input_norm=running,normalize_reward=true" "$dlr" &
  search halfcheetah brax_d1e4 brax "" "disc_learning_rate=1e-4,3e-5" &
fi
wait
cp benchmarks/results/recipe_search_* "$out/" 2>/dev/null
cat "$out/job.txt"
