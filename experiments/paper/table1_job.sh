#!/usr/bin/env bash
# One device command of Table 1: reproduce_programs.sh's processes side by side on one card,
# packed under OUT in at most 7 files, since the device returns at most 8, two folders down:
#   OUT/job.txt          the command, the card, the commit, the job id and each process's exit
#                        time (experiments/table1_jobs.py reads it into Table 1's job ledger)
#   OUT/trees.tar.gz     the task trees r_<task>_<methods>/<task>/ and the processes' logs
#   OUT/runs.tar.gz      the run directories without their checkpoints
#   OUT/cache.tar.gz.N   JAX's compile cache after the command, in parts of 15 MiB (left out
#                        past four: cat OUT/cache.tar.gz.* | tar -xz -C .jaxcache)
# A run a time limit cuts cannot go on in a later command: a checkpoint holds every env's MJX
# state (Swimmer's 20-run and AIRL programs: 108 MB compressed, past the 16 MiB a returned
# file may hold), so job.txt only names such runs. The compile cache is ./.jaxcache unless
# CGAIL_JAX_CACHE_DIR names another: unpack the parts there and carry it, and the next
# command on the same kind of card loads the programs compiled before.
#   bash experiments/paper/table1_job.sh SECONDS OUT SPEC [SPEC ...] [-- REPRODUCE_FLAGS]
# SPEC and the flags are reproduce_programs.sh's; the work folder is a temporary one.
# PRIME="TASK:METHOD[,METHOD...] ..." also runs those programs beside the others for one
# chunk each (the same flags, then --max-seconds 1: the same compiled programs), only to
# fill the compile cache for a later command: their trees are not returned, their logs are
# (logs/prime_*.log). Compiling is CPU work, and the card's other programs go on meanwhile.
set -u
if [ $# -lt 3 ]; then
  echo "usage: bash experiments/paper/table1_job.sh SECONDS OUT TASK:METHOD[,METHOD...] ... [-- FLAGS]" >&2
  exit 2
fi
seconds=$1 out=$2
shift 2
mkdir -p "$out" || exit 2
work=$(mktemp -d)
here=$(cd "$(dirname "$0")" && pwd)
export CGAIL_JAX_CACHE_DIR=${CGAIL_JAX_CACHE_DIR:-$PWD/.jaxcache}
# the id every tree of this command records as its job (experiments/paper/jobs.py reads both)
export CGAIL_JOB=${CGAIL_JOB:-programs-$(date -u +%Y-%m-%dT%H:%M:%SZ)-$$}
{
  echo "# bash experiments/paper/table1_job.sh $seconds OUT $*"
  echo "# commit ${CGAIL_GIT_COMMIT:-$(git rev-parse HEAD 2>/dev/null || echo unknown)}, started $(date -u +%FT%TZ), job $CGAIL_JOB"
  nvidia-smi -L 2>/dev/null || echo "no nvidia-smi"
  echo "# compile cache $CGAIL_JAX_CACHE_DIR: $(find "$CGAIL_JAX_CACHE_DIR" -type f 2>/dev/null | wc -l) files at the start"
} >"$out/job.txt"
flags=() seen=0
for arg in "$@"; do
  if [ $seen = 1 ]; then flags+=("$arg"); elif [ "$arg" = "--" ]; then seen=1; fi
done
primes=()
for spec in ${PRIME:-}; do
  task=${spec%%:*} methods=${spec#*:}
  # shellcheck disable=SC2086  # the methods split on purpose
  timeout "$seconds" python3 experiments/reproduce.py --env "$task" --methods ${methods//,/ } \
    "${flags[@]+"${flags[@]}"}" --max-seconds 1 --results "$work/prime/r" --runs-dir "$work/prime/runs/${spec//[:,]/_}" \
    >"$work/prime_${spec//[:,]/_}.log" 2>&1 &
  primes+=($!)
done
bash "$here/reproduce_programs.sh" "$seconds" "$work" "$@" 2>&1 | tee -a "$out/job.txt"
status=${PIPESTATUS[0]}
for pid in "${primes[@]+"${primes[@]}"}"; do wait "$pid" || echo "# a PRIME process failed" >>"$out/job.txt"; done
mkdir -p "$work/logs" && mv "$work"/prime_*.log "$work/logs/" 2>/dev/null
# the runs that stopped short: their eval.json says chunks_done < chunks
python3 - "$work/runs" >>"$out/job.txt" <<'EOF'
import json, pathlib, sys
evals = {e.parent.relative_to(sys.argv[1]): json.loads(e.read_text())
         for e in sorted(pathlib.Path(sys.argv[1]).glob("*/*/eval.json"))}
short = [str(run) for run, d in evals.items() if d["chunks_done"] < d["chunks"]]
print("# short of their last chunk:", ", ".join(short) or "none")
EOF
tar -czf "$out/trees.tar.gz" -C "$work" $(cd "$work" && ls -d r_* logs 2>/dev/null)
tar -czf "$out/runs.tar.gz" -C "$work" --exclude=checkpoints runs
if [ -d "$CGAIL_JAX_CACHE_DIR" ]; then
  # in parts of 15 MiB, as the device returns files of at most 16; four parts at most, so
  # that with the wheels it can still be carried (64 MiB a call)
  tar -czf - -C "$CGAIL_JAX_CACHE_DIR" . | split -b 15M -d -a 1 - "$out/cache.tar.gz."
  parts=$(ls "$out"/cache.tar.gz.* | wc -l)
  if [ "$parts" -gt 4 ]; then
    echo "# cache left out: $parts parts of 15 MiB" >>"$out/job.txt"
    rm "$out"/cache.tar.gz.*
  fi
fi
ls -l "$out" >>"$out/job.txt"
exit "$status"
