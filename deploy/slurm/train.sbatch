#!/usr/bin/env bash
# yk6d train data-parallel under Slurm: srun starts one rank per task; each finds its rank in SLURM_PROCID,
# the world size in SLURM_NTASKS and rank 0's host in MASTER_ADDR (set below from the first node of the job).
# Ranks sum their gradients over Gloo (c10d); the effective batch is tasks x batch. Rank 0 writes the run.
#
#   sbatch deploy/slurm/train.sbatch --config configs/recipes/cpu-2h.yaml [key=value ...]
#
# Resume after a preemption with the same task count: `--resume runs/train/NAME/weights/last.pt`.
# Environment: YK6D (the yk6d binary; default: yk6d on PATH), MASTER_PORT (default 29500). docs/scale-out.md.
#SBATCH --job-name=yk6d-train
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=1
#SBATCH --cpus-per-task=2
#SBATCH --output=yk6d-train-%j.log
set -euo pipefail
MASTER_ADDR=$(scontrol show hostnames "$SLURM_JOB_NODELIST" | head -n 1)
export MASTER_ADDR MASTER_PORT=${MASTER_PORT:-29500}
# One LibTorch thread per CPU Slurm gave the task; the runs folder must be on a filesystem rank 0 can write.
exec srun --kill-on-bad-exit=1 "${YK6D:-yk6d}" train "$@" threads="${SLURM_CPUS_PER_TASK:-2}"
