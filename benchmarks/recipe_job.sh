#!/usr/bin/env bash
# One GPU job of the imitation-recipe work:
#   [TASKS="t1 t2"] bash benchmarks/recipe_job.sh SECONDS OUT [PLAN]
# PLAN t (default): run.py's default recipe (k = 0, 0.1, 1, 10 x 5 seeds, issue 41's
#   command) on each task of TASKS (default: halfcheetah), one after another, each alone on
#   the card: its scores after every chunk and its wall time (five programs side by side
#   slowed each other: benchmarks/results/shared_card_chunks-h200.md).
# PLAN m: what issue 42's grid costs beside C-GAIL/GAIL: reproduce.py's BC, DAgger and AIRL
#   programs (5 seeds, the recipes' budgets) on each task of TASKS (default: hopper), one
#   after another, each alone on the card.
# PLAN s: from a fresh policy (no BC warm start, PPO's running input statistics), GAIL
#   (k = 0) only, 2 seeds, seven programs side by side: on Ant and HalfCheetah brax's PPO
#   choices (their experts'), on Walker2d the recipe's PPO with Hopper's std floor; 2048
#   envs x 10 steps (JaxIRL's iteration; HalfCheetah also 256 x 20 x 4, its expert's), and
#   a state-only discriminator.
# PLAN g: plan s's 2048-env programs with the discriminator's ingredients, side by side: a
#   gradient penalty (weight 1 or 10), or running input statistics with a replay of past
#   policy samples and a 128 x 128 network (imitation's and JaxIRL's kind).
# PLAN f: from a fresh policy, GAIL only, 2 seeds, seven programs side by side: Walker2d
#   with Hopper's recipe (std floor 0.2) at 256 and 2048 envs, HalfCheetah under brax's PPO
#   choices (its expert's) at 256 envs, with and without the floor, and at 2048, Ant under
#   brax's PPO at 256 envs (its expert's 5 x 16 unrolls) and 2048; two learning rates or
#   entropy costs each.
# PLAN h: plan f's HalfCheetah and Walker2d programs alone, four side by side (in plan f
#   seven programs left them one chunk or none), learning rate 3e-4, 20 chunks.
# PLAN o: one program alone on the card per task of TASKS (default: walker2d halfcheetah),
#   one after another (side by side, plan h's programs slowed each other:
#   benchmarks/results/recipe_job_f-h200.md):
#   Walker2d with the std floor 0.2, HalfCheetah under brax's PPO, both at 2048 x 10, a
#   gradient penalty of weight 0 (off) or 10, entropy cost 1e-3 or 1e-2 (Ant's 1e-2 beat
#   1e-3 in plan f) and the discriminator's learning rate 3e-4 or 1e-4 crossed, 2 seeds,
#   16 runs, 1,200 iterations (24.6M steps) in 12 chunks (few evaluations: each is 1,000
#   sequential env steps).
# PLAN p: a task that is not built in (issue 61), on each task of TASKS (default:
#   playground:CheetahRun): its expert from its recipe (for CheetahRun HalfCheetah's, under
#   brax's PPO as HalfCheetah's expert was) at 2048 envs, a Playground task with the scalars
#   Playground tunes brax's PPO to on its Control Suite tasks (config/dm_control_suite_params.py:
#   discount 0.995, reward scale 10, entropy 1e-2, lr 1e-3; its sizes differ from the recipe's
#   and are not flags), kept as data/experts/<name>, then
#   32 demos from it as data/demos/<name>.npz, both copied to OUT; plan t then runs it (K
#   sets t's k list, e.g. K=0,10). Playground tasks need its wheels on the card: carry
#   .whl-playground (playground 0.2.0, lxml, mediapy; MJX's JAX implementation needs no
#   warp-lang) and install it with .whl.
# SECONDS bounds each program (compilation included; each stops before a chunk that would
# pass it); logs, run files, demos and the search tables are written under OUT.
set -u
if [ $# -lt 2 ] || [ $# -gt 3 ] || ! [[ $1 =~ ^[1-9][0-9]*$ ]] || ! [[ ${3:-t} =~ ^[tmsgfhop]$ ]]; then
  echo "usage: [TASKS=\"t1 t2\"] [K=k1,k2] [FLAGS=...] bash benchmarks/recipe_job.sh SECONDS OUT [t|m|s|g|f|h|o|p]" >&2
  exit 2
fi
seconds=$1 out=$2 plan=${3:-t}
mkdir -p "$out" || exit 2
out=$(cd "$out" && pwd)
cd "$(dirname "$0")/.."
case $plan in  # the share of the card's memory a process takes: plans s and f run seven
  s|f) share=0.12 ;;
  g) share=0.14 ;;
  h) share=0.2 ;;
  *) share=0.9 ;;
esac
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_MEM_FRACTION=${XLA_PYTHON_CLIENT_MEM_FRACTION:-$share}
start=$SECONDS
touch "$out/.start"  # the search tables this job writes are the ones newer than this
log() { echo "$1: exit $2 at $((SECONDS - start)) s" >> "$out/job.txt"; }
search() {  # task tag ppo static grid [recipe_search's other flags]; 256 envs a run
  local task=$1 tag=$2 ppo=$3 static=$4 grid=$5 name
  shift 5
  name=$(file_name "$task") || return
  timeout $((seconds + 30)) python benchmarks/recipe_search.py --env "$task" --tag "$tag" \
    --ppo "$ppo" --static "$static" --grid "$grid" --k 0,10 --seeds 2 \
    --total-steps 10000000 --chunks 20 --eval-episodes 32 --max-seconds "$seconds" "$@" \
    > "$out/search_${name}_$tag.log" 2>&1
  log "search $task $tag" $?
}
file_name() {  # the name a task's files go by (envs.file_name), the task passed as argv
  python -c 'import sys; from cgail_jax import envs; print(envs.file_name(sys.argv[1]))' "$1"
}
default() {  # task [run.py's other flags]
  local task=$1
  shift
  local name
  name=$(file_name "$task") || return
  timeout $((seconds + 30)) python experiments/run.py --env "$task" --k "${K:-0,0.1,1,10}" \
    --seeds 5 --max-seconds "$seconds" --out "$out/run_$name" "$@" > "$out/run_$name.log" 2>&1
  log "run.py $task" $?
}
if [ "$plan" = t ]; then
  # FLAGS: more run.py flags for every task, e.g. FLAGS="--fixed-horizon False"
  for task in ${TASKS:-halfcheetah}; do default "$task" ${FLAGS:-}; done
elif [ "$plan" = p ]; then
  for task in ${TASKS:-playground:CheetahRun}; do
    name=$(file_name "$task") || exit 2
    tuned=()
    [[ $task == playground:* ]] && tuned=(--discount 0.995 --reward-scale 10 \
      --entropy-cost 1e-2 --learning-rate 1e-3)
    timeout $((seconds + 30)) python experiments/train_expert.py --env "$task" --ppo brax \
      --num-envs 2048 "${tuned[@]}" --max-seconds "$seconds" --out "$out/expert_$name" \
      --save-expert "data/experts/$name" > "$out/expert_$name.log" 2>&1
    log "train_expert.py $task" $?
    timeout $((seconds + 30)) python experiments/make_demos.py --env "$task" \
      > "$out/demos_$name.log" 2>&1
    log "make_demos.py $task" $?
    mkdir -p "$out/data/experts" "$out/data/demos"
    cp -r "data/experts/$name" "$out/data/experts/" 2>/dev/null
    cp data/demos/"$name".* "$out/data/demos/" 2>/dev/null
  done
elif [ "$plan" = m ]; then
  for task in ${TASKS:-hopper}; do
    timeout $((seconds + 30)) python experiments/reproduce.py --env "$task" --methods airl bc \
      dagger --max-seconds "$seconds" --results "$out/results" --runs-dir "$out/runs_$task" \
      > "$out/reproduce_$task.log" 2>&1
    log "reproduce.py $task airl bc dagger" $?
  done
else
  scratch="normalize_observations=true,matmul_precision=default"
  e2048="num_envs=2048,unroll_length=10,num_unrolls=1,$scratch"
  floor="policy_min_std=0.2"
  s() {  # task tag ppo static grid total_steps chunks: GAIL from scratch, 2 seeds
    search "$1" "$2" "$3" "$4" "$5" --k 0 --init-from-bc 0 --total-steps "$6" --chunks "$7" \
      --eval-episodes 16
  }
fi
if [ "$plan" = s ]; then
  s ant brax_e2048 brax "$e2048" "learning_rate=3e-4;entropy_cost=1e-3,0" 20000000 10 &
  s ant brax_e2048_state brax "$e2048,disc_input=state" "learning_rate=3e-4;entropy_cost=1e-3,0" 20000000 10 &
  s halfcheetah brax_e256 brax "$scratch" "learning_rate=3e-4" 5000000 8 &
  s halfcheetah brax_e2048 brax "$e2048" "learning_rate=3e-4,1e-4" 10000000 10 &
  s halfcheetah brax_e2048_state brax "$e2048,disc_input=state" "learning_rate=3e-4" 10000000 10 &
  s walker2d floor_e2048 recipe "$e2048,$floor" "learning_rate=3e-4,1e-4" 10000000 10 &
  s walker2d floor_e2048_state recipe "$e2048,$floor,disc_input=state" "learning_rate=3e-4,1e-4" 10000000 10 &
elif [ "$plan" = g ]; then
  gp="gradient_penalty=true" small="disc_input_norm=running,replay_size=65536,disc_hidden=128x128"
  s ant brax_e2048_gp brax "$e2048,$gp" "entropy_cost=1e-3;grad_penalty=1,10" 30000000 12 &
  s ant brax_e2048_small brax "$e2048,$small" "entropy_cost=1e-3;disc_learning_rate=3e-4,1e-4" 30000000 12 &
  s halfcheetah brax_e2048_gp brax "$e2048,$gp" "grad_penalty=1,10" 15000000 12 &
  s halfcheetah brax_e2048_small brax "$e2048,$small" "disc_learning_rate=3e-4,1e-4" 15000000 12 &
  s walker2d floor_e2048_gp recipe "$e2048,$floor,$gp" "grad_penalty=1,10" 15000000 12 &
  s walker2d floor_e2048_small recipe "$e2048,$floor,$small" "disc_learning_rate=3e-4,1e-4" 15000000 12 &
elif [ "$plan" = f ]; then
  lr="learning_rate=3e-4,1e-4" ent="entropy_cost=1e-2,1e-3"
  s walker2d floor_e256 recipe "$scratch,$floor" "$lr" 10000000 10 &
  s walker2d floor_e2048 recipe "$e2048,$floor" "$lr" 10000000 10 &
  s halfcheetah brax_e256 brax "$scratch" "$lr" 10000000 10 &
  s halfcheetah brax_floor_e256 brax "$scratch,$floor" "$lr" 10000000 10 &
  s halfcheetah brax_e2048 brax "$e2048" "$lr" 10000000 10 &
  s ant brax_e256 brax "$scratch" "$ent" 20000000 10 &
  s ant brax_e2048 brax "$e2048" "$ent" 20000000 10 &
elif [ "$plan" = h ]; then
  lr="learning_rate=3e-4"
  s walker2d floor_e2048 recipe "$e2048,$floor" "$lr" 10000000 20 &
  s walker2d floor_e256 recipe "$scratch,$floor" "$lr" 10000000 20 &
  s halfcheetah brax_e2048 brax "$e2048" "$lr" 10000000 20 &
  s halfcheetah brax_e256 brax "$scratch" "$lr" 10000000 20 &
elif [ "$plan" = o ]; then
  grid="grad_penalty=0,10;entropy_cost=1e-3,1e-2;disc_learning_rate=3e-4,1e-4"
  gp="gradient_penalty=true"
  for task in ${TASKS:-walker2d halfcheetah}; do
    case $task in
      halfcheetah) s halfcheetah brax_e2048_gp_alone brax "$e2048,$gp" "$grid" 24576000 12 ;;
      walker2d) s walker2d floor_e2048_gp_alone recipe "$e2048,$floor,$gp" "$grid" 24576000 12 ;;
      *) echo "plan o: no program for $task" >> "$out/job.txt" ;;
    esac
  done
fi
wait
find benchmarks/results -name 'recipe_search_*' -newer "$out/.start" -exec cp {} "$out/" \;
cat "$out/job.txt"
