#!/usr/bin/env bash
# yk6d generate as a Slurm job array: array task i of N writes shard i/N (`--shard auto`), so the tasks together
# write the same dataset as one run, image for image (each image depends only on config, seed and index).
#
#   sbatch --array=0-3 deploy/slurm/generate.sbatch OUT COUNT [SEED [CONFIG [key=value ...]]]
#
# OUT: one dataset folder on a shared filesystem that every task writes into (shards share the folder, each
#   holds only its own scenes); or a pattern with %a, the array index, for one folder per task (node-local
#   disks), merged afterwards by copying: `cp -r OUT_0/. OUT_1/. ... MERGED/` then `yk6d check-labels MERGED`.
# Then check the result in a job that waits for the array:
#   sbatch --dependency=afterok:JOBID --wrap "yk6d check-labels OUT"
# A task that is killed or requeued resumes its own shard when it runs again (same arguments). To redo one
# failed task by hand, do not resubmit a smaller array (`--array=2` would be shard 0 of 1): run
# `yk6d generate ... --shard 2/4` with the array's other arguments.
# Environment: YK6D (the yk6d binary; default: yk6d on PATH). Images per node-hour: docs/scale-out.md.
#SBATCH --job-name=yk6d-generate
#SBATCH --array=0-3
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=2
#SBATCH --output=yk6d-generate-%A_%a.log
#SBATCH --requeue
set -euo pipefail
if (($# < 2)); then
  echo "usage: sbatch --array=0-N deploy/slurm/generate.sbatch OUT COUNT [SEED [CONFIG [key=value ...]]]" >&2
  exit 2
fi
out=$1 count=$2 seed=${3:-0} config=${4:-}
shift $(($# < 4 ? $# : 4))
[[ -n ${SLURM_ARRAY_TASK_ID:-} ]] || { echo "generate.sbatch: not a job array task (submit with sbatch --array=0-N)" >&2; exit 2; }
out=${out//%a/$SLURM_ARRAY_TASK_ID}
args=(generate --out "$out" --count "$count" --seed "$seed" --shard auto)
[[ -n $config ]] && args+=(--config "$config")
exec "${YK6D:-yk6d}" "${args[@]}" "$@"
