#!/usr/bin/env bash
# Combines the parts of split frames (scripts/slurm/split-frame.sbatch) into the frames:
# for every frame of the job (the scene's, or --frames), `volbatch composite` of its N parts
# into the frame's output name. Give it the same N, scene and flags as the array; submit it
# with a dependency on the array (scripts/slurm/split-frame.sh does both). Exits 1 naming
# the first frame whose parts are missing or do not belong together.
#
#   sbatch --dependency=afterok:<array job> scripts/slurm/composite.sbatch N scene.toml [flags]
#SBATCH --job-name=volbatch-composite
#SBATCH --cpus-per-task=2
#SBATCH --output=volbatch-composite-%j.log
set -euo pipefail
if [[ $# -lt 2 ]]; then
  echo "usage: sbatch $0 N scene.toml [volbatch render flags...]" >&2
  exit 2
fi
bricks="$1"
scene="$2"
shift 2
volbatch="${VOLBATCH:-volbatch}"
# Each frame's output name, from the dry run of the same job (one JSON line per frame).
outputs=$("$volbatch" render "$scene" --dry-run "$@" | sed -n 's/.*"output":"\([^"]*\)".*/\1/p')
[[ -n "$outputs" ]] || { echo "$0: the job has no frames" >&2; exit 2; }
n=0
while IFS= read -r frame; do
  stem="${frame%.*}"
  parts=()
  for ((i = 0; i < bricks; i++)); do parts+=("$stem.brick-$i-of-$bricks.exr"); done
  "$volbatch" composite "${parts[@]}" --output "$frame" || exit 1
  n=$((n + 1))
done <<< "$outputs"
echo "composited $n frame(s) of $bricks bricks each"
