"""hpc_lfdem: 2D LF-DEM suspensions on MPI + PETSc, and their rigid clusters."""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

__version__ = "0.1.0"


def _numba_cache_dir() -> str:
    """A numba cache directory keyed by a hash of this package's sources.

    numba decides whether a cached kernel is stale from its own source file only, so a kernel
    that calls a changed kernel in another file (assembly.pair_terms calling
    pairs.repulsion.magnitude) would silently keep the old code. Keying the directory by all
    sources makes any change start a fresh cache. The base is NUMBA_CACHE_DIR if set (jobs,
    tools), else ~/.cache/hpc_lfdem/numba."""
    digest = hashlib.sha1()
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        digest.update(path.read_bytes())
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.path.expanduser("~"), ".cache", "hpc_lfdem", "numba")
    return os.path.join(base, f"{__version__}-{digest.hexdigest()[:12]}")


def _set_numba_cache() -> None:
    path = _numba_cache_dir()
    import numba.core.config as config    # kernels are compiled later, so this still applies
    config.CACHE_DIR = path


_set_numba_cache()


def open_run(path: str):
    """Open a run file read-only (hpc_lfdem.io.reader.Run; no MPI needed)."""
    from hpc_lfdem.io.reader import open_run as _open_run
    return _open_run(path)
