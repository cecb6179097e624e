#!/bin/bash
# One state point of a study per array task (SLURM_ARRAY_TASK_ID = line of DIR/points.txt,
# counted from 0). Make the workspace first:  hpc-lfdem study init STUDY.toml DIR
# then submit with the number of points and a throttle (here 50 running at a time):
#   sbatch --array=0-$(( $(wc -l < DIR/points.txt) - 1 ))%50 jobs/study_array.sbatch DIR
# A finished point is skipped, an unfinished one continued. Ranks per point: [study] ranks
# in the study file (mpirun inside).
# SLURM sends SIGUSR1 to this script 120 s before the time limit (--signal=B:USR1@120); the
# script passes it to the study runner, which passes it to the point's run (it stops at the
# next step with a final snapshot and checkpoint) and exits 75; the script then submits this
# task again (one task, same index: sbatch --array=K), and the next job continues the point
# from its checkpoint. At most MAX_JOBS jobs per point.
#SBATCH --job-name=lfdem-study
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --time=24:00:00
#SBATCH --output=%x-%A_%a.out
#SBATCH --open-mode=append
#SBATCH --signal=B:USR1@120
set -euo pipefail
dir=${1:?usage: sbatch --array=0-K%M jobs/study_array.sbatch DIR}
here=${SLURM_SUBMIT_DIR:-$(pwd)}
PYTHON=${PYTHON:-$here/.venv/bin/python}
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1
export NUMBA_CACHE_DIR=${NUMBA_CACHE_DIR:-$here/.venv/numba-cache}
export CHAIN_JOB=$(( ${CHAIN_JOB:-0} + 1 ))
MAX_JOBS=${MAX_JOBS:-20}
task=$SLURM_ARRAY_TASK_ID

# The runner runs in the background so that this shell can catch SLURM's USR1 (bash runs a
# trap only between commands, and `wait` is one) and pass it on.
"$PYTHON" -m hpc_lfdem.cli study run "$dir" --index "$task" -j 1 &
child=$!
trap 'echo "USR1/TERM: stopping the study point"; kill -USR1 $child 2>/dev/null' USR1 TERM
set +e                                 # wait returns 128+n when the trap interrupts it
wait $child; rc=$?
while kill -0 $child 2>/dev/null; do wait $child; rc=$?; done
wait $child 2>/dev/null; last=$?         # the runner's own code, if not collected yet
[ "$last" -ne 127 ] && rc=$last
set -e
trap - USR1 TERM
echo "study exited with $rc"

# 0: the point is done (finished or jammed); 75: stopped, resubmit; else failed (log.txt).
if [ "$rc" -eq 75 ]; then
  if [ "$CHAIN_JOB" -ge "$MAX_JOBS" ]; then
    echo "chain: $MAX_JOBS jobs for task $task, not resubmitting"
    exit 75
  fi
  # the job script itself: SLURM runs a spooled copy as $0, so ask for the submitted one
  script=${CHAIN_SCRIPT:-$(scontrol show job "${SLURM_JOB_ID:-0}" 2>/dev/null \
                           | sed -n 's/^ *Command=\([^ ]*\).*/\1/p')}
  echo "chain: resubmitting $script for task $task"
  sbatch --export=ALL --array="$task" "$script" "$dir"
  exit 0
fi
exit "$rc"
