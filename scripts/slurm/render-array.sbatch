#!/usr/bin/env bash
# Renders a volbatch scene as a Slurm job array: task I of N renders the frames at positions
# p with p mod N == I (`--shard slurm` reads SLURM_ARRAY_TASK_ID/_MIN/_COUNT), skipping
# frames already complete (`--resume`), so a requeued or re-submitted array only renders what
# is missing. Progress goes to the task's log as JSON lines; the exit code follows
# docs/farm.md (0 done, 1 some frames failed, 2 bad scene/arguments, 3 missing input,
# 130/143 interrupted -- Slurm sends SIGTERM at the time limit; the frame in flight finishes).
#
#   sbatch --array=0-7 scripts/slurm/render-array.sbatch scene.toml [volbatch render flags]
#   VOLBATCH=/path/to/volbatch sbatch --array=0-3 ... (default: volbatch on PATH)
#
# Extra flags are passed on, e.g. `--frames 1-240 --output /scratch/$USER/shot/f.####.exr`.
#SBATCH --job-name=volbatch
#SBATCH --cpus-per-task=2
#SBATCH --output=volbatch-%A_%a.log
#SBATCH --signal=TERM@60
set -euo pipefail
if [[ $# -lt 1 ]]; then
  echo "usage: sbatch --array=0-(N-1) $0 scene.toml [volbatch render flags...]" >&2
  exit 2
fi
if [[ -z "${SLURM_ARRAY_TASK_ID:-}" ]]; then
  echo "$0: not in a job array (SLURM_ARRAY_TASK_ID unset); submit it with sbatch --array=0-(N-1)" >&2
  exit 2
fi
scene="$1"
shift
exec "${VOLBATCH:-volbatch}" render "$scene" \
  --shard slurm \
  --resume \
  --threads "${SLURM_CPUS_PER_TASK:-0}" \
  --progress json \
  "$@"
