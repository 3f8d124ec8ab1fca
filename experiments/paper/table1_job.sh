#!/usr/bin/env bash
# One device command of Table 1: reproduce_programs.sh's processes side by side on one card,
# packed under OUT in four files, since the device returns at most 8, two folders down:
#   OUT/job.txt          the command, the card, the commit and each process's exit time
#   OUT/trees.tar.gz     the task trees r_<task>_<methods>/<task>/ and the processes' logs
#   OUT/runs.tar.gz      the run directories without their checkpoints
#   OUT/resume.tar.gz    the last checkpoint of each run that stopped before its last chunk,
#                        for experiments/run.py --resume in a later command (absent if none)
#   bash experiments/paper/table1_job.sh SECONDS OUT SPEC [SPEC ...] [-- REPRODUCE_FLAGS]
# SPEC and the flags are reproduce_programs.sh's; the work folder is a temporary one.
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
{
  echo "# bash experiments/paper/table1_job.sh $seconds OUT $*"
  echo "# commit ${CGAIL_GIT_COMMIT:-$(git rev-parse HEAD 2>/dev/null || echo unknown)}, started $(date -u +%FT%TZ)"
  nvidia-smi -L 2>/dev/null || echo "no nvidia-smi"
} >"$out/job.txt"
bash "$here/reproduce_programs.sh" "$seconds" "$work" "$@" 2>&1 | tee -a "$out/job.txt"
status=${PIPESTATUS[0]}
# the runs that stopped short: their eval.json says chunks_done < chunks
short=$(python3 - "$work/runs" <<'EOF'
import json, pathlib, sys
for e in sorted(pathlib.Path(sys.argv[1]).glob("*/*/eval.json")):
  d = json.loads(e.read_text())
  if d["chunks_done"] < d["chunks"]:
    ckpts = sorted((e.parent / "checkpoints").glob("chunk_*"))
    if ckpts:
      print(ckpts[-1].relative_to(sys.argv[1]))
EOF
)
echo "# short of their last chunk: ${short:-none}" >>"$out/job.txt"
tar -czf "$out/trees.tar.gz" -C "$work" $(cd "$work" && ls -d r_* logs 2>/dev/null)
tar -czf "$out/runs.tar.gz" -C "$work" --exclude=checkpoints runs
if [ -n "$short" ]; then
  # shellcheck disable=SC2086  # one path per line
  tar -czf "$out/resume.tar.gz" -C "$work/runs" $short
fi
ls -l "$out" >>"$out/job.txt"
exit "$status"
