#!/usr/bin/env bash
# The test command: serial suite, then the two-rank suite under mpirun -n 2. Extra arguments go to
# pytest (e.g. `-m slow` for the slow validation set). Exits non-zero when any test fails.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
bash "$here/tools/setup.sh"
py="$here/.venv/bin/python"
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$here/.venv/numba-cache}"
mpiflags="--oversubscribe"
[ "$(id -u)" -eq 0 ] && export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
cd "$here"
status=0
run_suite() {   # pytest's exit code 5 (nothing selected, e.g. -m slow on the MPI suite) is fine
  local rc=0
  "$@" || rc=$?
  if [ "$rc" -eq 5 ]; then echo "(no tests selected in this suite)"; rc=0; fi
  [ "$rc" -eq 0 ] || status=$rc
}
echo "== serial suite"
# llvmlite's own DeprecationWarning (Debian's numba 0.56 on Python 3.11) is not ours to fix
run_suite "$py" -m pytest -W "ignore:path is deprecated" tests/unit tests/validation "$@"
echo "== two-rank suite (mpirun -n 2)"
# a rank whose test fails alone leaves the other waiting: bound the suite
run_suite timeout 1200 mpirun -n 2 $mpiflags "$py" -m mpi4py -m pytest --color=no \
  -W "ignore:path is deprecated" tests/mpi "$@"
exit "$status"
