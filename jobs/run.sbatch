#!/bin/bash
# One multi-node hpc-lfdem run. Copy, edit the #SBATCH lines and the variables below, submit:
#     sbatch jobs/run.sbatch scenes/my_scene.toml
# Sizing (jobs/README.md): slabs along y, so ranks <= Ly / reach (reach ~ 3.65 a with the
# default physics) and keep >= 2000 particles per rank; at N/P below ~1000 the per-step cost
# is dominated by the solver's and the halo's fixed costs and more ranks stop helping.
#SBATCH --job-name=lfdem
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=32          # one rank per core; the engine is single-threaded
#SBATCH --cpus-per-task=1
#SBATCH --time=12:00:00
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
OUTDIR=${OUTDIR:-$PWD/runs/$SLURM_JOB_NAME-$SLURM_JOB_ID}
mkdir -p "$OUTDIR"
cp "$SCENE" "$OUTDIR/"
echo "job $SLURM_JOB_ID: $SLURM_NTASKS ranks on $SLURM_JOB_NUM_NODES nodes ($SLURM_JOB_NODELIST)"
echo "scene $SCENE -> $OUTDIR"

# srun starts the MPI ranks (PMI/PMIx); --cpu-bind=cores pins one rank per core.
srun --cpu-bind=cores "$PYTHON" -m mpi4py -m hpc_lfdem.cli run "$SCENE" \
    -o "$OUTDIR/run.h5" "$@"
