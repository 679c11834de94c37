#!/usr/bin/env bash
# One brick of a split frame, as a task of a Slurm job array: task I of an N-task array
# renders brick I of N of every frame (`--bricks N --brick slurm`) to the output name with
# `.brick-I-of-N.exr`, skipping parts already complete (`--resume`). The parts are combined
# by scripts/slurm/composite.sbatch, submitted after the array (scripts/slurm/split-frame.sh
# does both). Exit codes follow docs/farm.md.
#
#   sbatch --array=0-(N-1) scripts/slurm/split-frame.sbatch N scene.toml [volbatch render flags]
#   VOLBATCH=/path/to/volbatch ... (default: volbatch on PATH)
#SBATCH --job-name=volbatch-brick
#SBATCH --cpus-per-task=2
#SBATCH --output=volbatch-brick-%A_%a.log
#SBATCH --signal=TERM@60
set -euo pipefail
if [[ $# -lt 2 ]]; then
  echo "usage: sbatch --array=0-(N-1) $0 N scene.toml [volbatch render flags...]" >&2
  exit 2
fi
if [[ -z "${SLURM_ARRAY_TASK_ID:-}" ]]; then
  echo "$0: not in a job array (SLURM_ARRAY_TASK_ID unset); submit it with sbatch --array=0-(N-1)" >&2
  exit 2
fi
bricks="$1"
scene="$2"
shift 2
exec "${VOLBATCH:-volbatch}" render "$scene" \
  --bricks "$bricks" --brick slurm \
  --resume \
  --threads "${SLURM_CPUS_PER_TASK:-0}" \
  --progress json \
  "$@"
