#!/usr/bin/env bash
# Submits a split-frame render: a job array of N bricks (split-frame.sbatch), then the
# compositing job (composite.sbatch) that starts when every brick has succeeded.
# Prints the two job ids. Extra sbatch options go in SBATCH_ARRAY_OPTS (e.g. --cpus-per-task=8).
#
#   scripts/slurm/split-frame.sh N scene.toml [volbatch render flags...]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
if [[ $# -lt 2 ]]; then
  echo "usage: $0 N scene.toml [volbatch render flags...]" >&2
  exit 2
fi
bricks="$1"
# shellcheck disable=SC2086
array=$(sbatch --parsable ${SBATCH_ARRAY_OPTS:-} --array=0-$((bricks - 1)) "$here/split-frame.sbatch" "$@")
array="${array%%;*}"
composite=$(sbatch --parsable --dependency=afterok:"$array" "$here/composite.sbatch" "$@")
echo "bricks: job $array (array of $bricks); composite: job ${composite%%;*}"
