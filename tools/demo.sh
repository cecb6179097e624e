#!/usr/bin/env bash
# The main job on the built-in default scene (N=500, φ=0.76, σ=100, μ=1, strain 1) on two
# ranks, then the rigid-cluster analysis of its snapshots. Prints where the results are.
# Extra arguments go to `hpc-lfdem run` (e.g. --set run.strain=3).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
bash "$here/tools/setup.sh"
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$here/.venv/numba-cache}"
[ "$(id -u)" -eq 0 ] && export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
out="$here/runs/default.h5"
mpirun -n 2 --oversubscribe "$here/.venv/bin/python" -m mpi4py -m hpc_lfdem.cli run \
  -o "$out" --overwrite "$@"
mpirun -n 2 --oversubscribe "$here/.venv/bin/python" -m mpi4py -m hpc_lfdem.cli rigidity "$out"
echo "run file with time series, snapshots and rigidity: $out"
