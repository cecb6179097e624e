#!/bin/bash
# One multi-node hpc-lfdem run as a restart chain. Copy, edit the #SBATCH lines and the
# variables below, submit once:
#     sbatch jobs/run.sbatch scenes/my_scene.toml
# SLURM sends SIGUSR1 to this script 300 s before the time limit (--signal=B:USR1@300); the
# script passes it to the ranks, which stop at the next step with a final snapshot and a
# checkpoint (exit 75); the script then submits itself again, and the next job continues
# the run with `--resume` (same OUTDIR). The chain ends when the run is finished (or after
# MAX_JOBS jobs, or at any other error).
# Sizing (jobs/README.md): slabs along y, so ranks <= Ly / reach (reach ~ 3.65 a with the
# default physics) and keep >= 2000 particles per rank; at N/P below ~1000 the per-step cost
# is dominated by the solver's and the halo's fixed costs and more ranks stop helping.
#SBATCH --job-name=lfdem
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=32          # one rank per core; the engine is single-threaded
#SBATCH --cpus-per-task=1
#SBATCH --time=12:00:00
#SBATCH --signal=B:USR1@300           # 5 min before the limit: stop, snapshot, checkpoint
#SBATCH --open-mode=append
#SBATCH --output=%x-%j.out
##SBATCH --partition=compute
##SBATCH --account=myproject

set -euo pipefail

# --- environment (examples; use your site's modules or the venv from README.md) ----------
# module purge
# module load gcc/12 openmpi/4.1 petsc/3.18 hdf5/1.12 python/3.11
# source "$HOME/hpc_lfdem/.venv/bin/activate"
PYTHON=${PYTHON:-python3}

# --- one thread per rank: MUMPS/BLAS/numba threads would fight the MPI ranks for cores ----
export OMP_NUM_THREADS=1
export OPENBLAS_NUM_THREADS=1
export MKL_NUM_THREADS=1
export NUMBA_NUM_THREADS=1
# numba's compiled kernels: cache on a shared file system so all ranks and later jobs reuse
# them (first compilation costs ~10 s per rank). Node-local alternative:
#   export NUMBA_CACHE_DIR=${TMPDIR:-/tmp}/numba-$SLURM_JOB_ID
export NUMBA_CACHE_DIR=${NUMBA_CACHE_DIR:-$HOME/.cache/hpc_lfdem/numba}
mkdir -p "$NUMBA_CACHE_DIR"

# --- input and output ----------------------------------------------------------------------
SCENE=${1:?usage: sbatch jobs/run.sbatch SCENE.toml [extra hpc-lfdem run args]}
shift
# the chain keeps one OUTDIR for all its jobs (exported to the resubmitted job)
export OUTDIR=${OUTDIR:-$PWD/runs/$SLURM_JOB_NAME-$SLURM_JOB_ID}
export CHAIN_JOB=$(( ${CHAIN_JOB:-0} + 1 ))
MAX_JOBS=${MAX_JOBS:-50}
RUN="$OUTDIR/run.h5"
mkdir -p "$OUTDIR"
[ -e "$OUTDIR/$(basename "$SCENE")" ] || cp "$SCENE" "$OUTDIR/"
echo "job $SLURM_JOB_ID (chain job $CHAIN_JOB): $SLURM_NTASKS ranks on $SLURM_JOB_NUM_NODES nodes"
echo "scene $SCENE -> $OUTDIR"

if [ -e "$RUN.ckpt" ] || [ -e "$RUN.ckpt.prev" ]; then
  ARGS=(--resume "$RUN" "$@")          # --set may change only the run.* loop keys
else
  ARGS=("$SCENE" -o "$RUN" "$@")
fi
SRUN=${SRUN:-srun --cpu-bind=cores}     # or SRUN=mpirun (Open MPI's launcher, same codes)

# srun starts the MPI ranks (PMI/PMIx); --cpu-bind=cores pins one rank per core. It runs in
# the background so that this shell can catch SLURM's USR1 and pass it on to the ranks.
# Always as USR1, also for a TERM: srun and mpirun forward USR1 to every rank and report the
# ranks' code (75); mpirun cannot forward TERM: it kills the ranks 1 s after its own TERM
# and reports 1 (docs/format.md, "Launchers").
$SRUN "$PYTHON" -m mpi4py -m hpc_lfdem.cli run "${ARGS[@]}" &
child=$!
trap 'echo "USR1/TERM: stopping the run"; kill -USR1 $child 2>/dev/null' USR1 TERM
set +e                                 # wait returns 128+n when the trap interrupts it
wait $child; rc=$?
while kill -0 $child 2>/dev/null; do wait $child; rc=$?; done
wait $child 2>/dev/null; last=$?         # the run's own code, if not collected yet
[ "$last" -ne 127 ] && rc=$last
set -e
trap - USR1 TERM
echo "run exited with $rc"

# Decide on the run file's status, not only on the exit code (a launcher may report its own
# code, and the signal may come just as the run ends): 0 finished, 5 jammed: done;
# 4 stopped (exit 75, checkpoint written), 6 dead (killed without its stop): resubmit.
st=0; "$PYTHON" -m hpc_lfdem.cli status "$RUN" || st=$?
case "$st" in
  0|5) echo "chain: run done"; exit 0 ;;
  4|6)
    if [ "$CHAIN_JOB" -ge "$MAX_JOBS" ]; then
      echo "chain: $MAX_JOBS jobs done, not resubmitting; continue with --resume $RUN"
      exit 75
    fi
    # the job script itself: SLURM runs a spooled copy as $0, so ask for the submitted one
    script=${CHAIN_SCRIPT:-$(scontrol show job "$SLURM_JOB_ID" 2>/dev/null \
                             | sed -n 's/^ *Command=\([^ ]*\).*/\1/p')}
    echo "chain: resubmitting $script to continue $RUN"
    sbatch --export=ALL "$script" "$SCENE" "$@"
    exit 0 ;;
  *) echo "chain: run exited with $rc, status code $st; not resubmitting"
     [ "$rc" -ne 0 ] && exit "$rc"; exit 1 ;;
esac
