#!/usr/bin/env bash
# One GPU job: GAIL (k = 0) at the fixed horizon (every program's static fixed_horizon=true;
# the recipes' default at fee50e0, when the two jobs of 2026-12-25 ran), where Walker2d's
# 20-run program ended near 0 (D saturates: 0.999 on expert, 0.001-0.003 on the
# policy's samples, the reward's std 0.04-0.08). Six programs side by side, 2 seeds each:
# on Walker2d four variants against saturation (a gradient penalty of weight 1 or 10; the
# reward standardised by its running statistics, imitation's RunningNorm; the logit reward
# log D - log(1 - D); the penalty with the standardised reward), the discriminator's
# learning rate 3e-4 or 1e-4 where a grid has room; on Hopper and Ant their defaults,
# k = 0 and 10, to tell whether they need re-tuning at all. PLAN 2: the lever plan 1 found
# (the gradient penalty; side by side, six programs reached 5 of 20 chunks), three
# programs: Walker2d at weights 0.3, 1 and 3, Hopper at 1 and 10, Ant's default (plan 1's
# Ant program failed on a bug since mended). PLAN 3 (after Ant's penalty of 10 reached 0.77
# from 0.12): Walker2d at weights 3 and 10, each at the expert's entropy cost and at 1e-2
# (HalfCheetah's, which needed weight 10); Hopper at Walker2d's 2048 envs x 10 steps (its
# own 256 x 20 x 4 made 28-55 s chunks side by side) at weights 1 and 10. PLAN 4 (after
# entropy 1e-2 lifted Walker2d's weight 3 to 0.73): Walker2d at weight 3 by entropy 1e-2 and
# 3e-2, Hopper at 2048 x 10 by weights 1 and 3 at entropy 1e-2. PLAN 5 (Walker2d plateaued at
# 0.73, Hopper's seeds at 0.58 and 0.97): both at weight 3 and entropy 1e-2 by the
# discriminator's learning rate 1e-4 or 3e-4, Walker2d also by the discount 0.98 (imitation's
# Walker) or 0.99. PLAN 6 (Ant's weight 10 still rose 0.05 a chunk at 20M steps; 30M would
# not fit the 20-run program in one 10-minute job), alone: Ant at its 20M steps by the
# penalty's weight 10 or 30 and the policy's learning rate 3e-4 or 6e-4.
# Ant's own search (weights 1 and 10, alone on the card) ran after
# benchmarks/nonfinite_guard.py in one job:
#   python benchmarks/recipe_search.py --env ant --tag fh_gp --k 0 --seeds 2 \
#     --total-steps 20070400 --chunks 20 --eval-episodes 32 --max-seconds 319 \
#     --static fixed_horizon=true,gradient_penalty=true --grid grad_penalty=1,10
#   bash benchmarks/fixed_horizon_search.sh SECONDS OUT [1|2|3|4|5|6]
set -u
if [ $# -lt 2 ] || [ $# -gt 3 ] || ! [[ ${3:-1} =~ ^[1-6]$ ]]; then
  echo "usage: bash benchmarks/fixed_horizon_search.sh SECONDS OUT [1|2|3|4|5|6]" >&2
  exit 2
fi
seconds=$1 out=$2 plan=${3:-1}
mkdir -p "$out" && out=$(cd "$out" && pwd) || exit 2
cd "$(dirname "$0")/.."
share=0.14
[ "$plan" = 2 ] && share=0.28
[ "$plan" -ge 3 ] && share=0.45
[ "$plan" = 6 ] && share=0.9
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_MEM_FRACTION=${XLA_PYTHON_CLIENT_MEM_FRACTION:-$share}
start=$SECONDS
touch "$out/.start"
search() {  # task tag k static [recipe_search's other flags]
  local task=$1 tag=$2 k=$3 static=fixed_horizon=true${4:+,$4}
  shift 4
  (timeout $((seconds + 30)) python benchmarks/recipe_search.py --env "$task" --tag "$tag" \
     --k "$k" --seeds 2 --total-steps "${TOTAL:-$(steps "$task")}" --chunks "${CHUNKS:-20}" \
     --eval-episodes 32 \
     --max-seconds "$seconds" --static "$static" "$@" > "$out/search_${task}_$tag.log" 2>&1
   echo "search $task $tag: exit $? at $((SECONDS - start)) s" >> "$out/job.txt") &
}
steps() { python -c 'import sys; from cgail_jax import recipes; print(recipes.IMITATION[sys.argv[1]].total_steps)' "$1"; }
if [ "$plan" = 1 ]; then
  search walker2d fh_gp 0 gradient_penalty=true --grid "grad_penalty=1,10"
  search walker2d fh_norm 0 normalize_reward=true --grid "disc_learning_rate=3e-4,1e-4"
  search walker2d fh_logit 0 reward=logit --grid "disc_learning_rate=3e-4,1e-4"
  search walker2d fh_gp_norm 0 gradient_penalty=true,normalize_reward=true \
    --grid "grad_penalty=10"
  search hopper fh_default 0,10 ""
  search ant fh_default 0,10 ""
elif [ "$plan" = 3 ]; then
  search walker2d fh_gp3 0 gradient_penalty=true --grid "grad_penalty=3,10;entropy_cost=1e-3,1e-2"
  search hopper fh_gp_2048 0 gradient_penalty=true,num_envs=2048,unroll_length=10,num_unrolls=1 \
    --grid "grad_penalty=1,10"
elif [ "$plan" = 4 ]; then
  search walker2d fh_gp4 0 gradient_penalty=true --grid "grad_penalty=3;entropy_cost=1e-2,3e-2"
  search hopper fh_gp4_2048 0 gradient_penalty=true,num_envs=2048,unroll_length=10,num_unrolls=1 \
    --grid "grad_penalty=1,3;entropy_cost=1e-2"
elif [ "$plan" = 5 ]; then
  search walker2d fh_gp5 0 gradient_penalty=true \
    --grid "grad_penalty=3;entropy_cost=1e-2;disc_learning_rate=1e-4,3e-4;discount=0.98,0.99"
  search hopper fh_gp5_2048 0 gradient_penalty=true,num_envs=2048,unroll_length=10,num_unrolls=1 \
    --grid "grad_penalty=3;entropy_cost=1e-2;disc_learning_rate=1e-4,3e-4"
elif [ "$plan" = 6 ]; then
  search ant fh_gp6 0 gradient_penalty=true \
    --grid "grad_penalty=10,30;learning_rate=3e-4,6e-4"
else
  search walker2d fh_gp2 0 gradient_penalty=true --grid "grad_penalty=0.3,1,3"
  search hopper fh_gp 0 gradient_penalty=true --grid "grad_penalty=1,10"
  search ant fh_default2 0 ""
fi
wait
find benchmarks/results -name 'recipe_search_*' -newer "$out/.start" -exec cp {} "$out/" \;
