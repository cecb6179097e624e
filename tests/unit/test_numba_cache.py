"""numba's cache is keyed by a hash of all package sources (numba itself only checks the file
of each kernel, so a kernel calling a changed kernel in another file would keep stale code)."""
from __future__ import annotations

import hashlib
from pathlib import Path

import numba.core.config as config

import hpc_lfdem


def test_cache_directory_is_keyed_by_all_sources():
    root = Path(hpc_lfdem.__file__).parent
    digest = hashlib.sha1()
    files = sorted(root.rglob("*.py"))
    for path in files:
        digest.update(path.read_bytes())
    assert any(p.parent.name == "pairs" for p in files)        # sub-packages are included
    assert config.CACHE_DIR.endswith(digest.hexdigest()[:12])
    assert config.CACHE_DIR == hpc_lfdem._numba_cache_dir()
