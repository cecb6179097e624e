#!/bin/bash
# One state point of a study per array task (SLURM_ARRAY_TASK_ID = line of DIR/points.txt,
# counted from 0). Make the workspace first:  hpc-lfdem study init STUDY.toml DIR
# then submit with the number of points and a throttle (here 50 running at a time):
#   sbatch --array=0-$(( $(wc -l < DIR/points.txt) - 1 ))%50 jobs/study_array.sbatch DIR
# A finished point is skipped, an unfinished one continued (a requeued or timed-out task
# just runs again). Ranks per point: [study] ranks in the study file (mpirun inside).
#SBATCH --job-name=lfdem-study
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --time=24:00:00
#SBATCH --output=%x-%A_%a.out
#SBATCH --signal=TERM@120
set -euo pipefail
dir=${1:?usage: sbatch --array=0-K%M jobs/study_array.sbatch DIR}
here=${SLURM_SUBMIT_DIR:-$(pwd)}
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1
export NUMBA_CACHE_DIR=${NUMBA_CACHE_DIR:-$here/.venv/numba-cache}
"$here/.venv/bin/hpc-lfdem" study run "$dir" --index "$SLURM_ARRAY_TASK_ID" -j 1
