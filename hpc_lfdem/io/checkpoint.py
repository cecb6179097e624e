"""Checkpoints: the whole state a run needs to continue, in a small HDF5 file next to the run
file (RUN.h5.ckpt, the one before it RUN.h5.ckpt.prev).

Written atomically: rank 0 writes RUN.h5.ckpt.tmp, flushes and fsyncs it, renames the current
checkpoint to .prev and the new one into place (and fsyncs the directory). A kill at any
moment leaves a complete .ckpt or a complete .prev. Rows are sorted by global id (particles)
and by global id pair (pairs), so a checkpoint does not depend on the rank count; the slab
cuts of the rank count that wrote it are kept for a bitwise continuation on as many ranks.
"""
from __future__ import annotations

import os

import h5py
import numpy as np

from hpc_lfdem.parallel.reduce import gather_sorted

FORMAT = 1
SUFFIX, PREV, TMP = ".ckpt", ".ckpt.prev", ".ckpt.tmp"


class CheckpointError(ValueError):
    """A checkpoint that cannot be read or does not fit the run; the message says why."""


def paths(run_path: str) -> tuple[str, str, str]:
    """(checkpoint, previous checkpoint, temporary) paths of a run file."""
    return run_path + SUFFIX, run_path + PREV, run_path + TMP


def write(run_path: str, sim, run_info: dict, fsync: bool = True) -> str | None:
    """Write the checkpoint of `sim` (every rank calls). `run_info`: numbers of the run loop
    (rows and snapshots already in the run file, next snapshot strain, ...), stored as
    attributes. Returns the path on rank 0, None elsewhere. Raises OSError on rank 0 when the
    write fails (the previous checkpoints are then untouched)."""
    st = sim.checkpoint_state()
    comm = sim.comm
    parts = gather_sorted(comm, st["gid"], *[st["particles"][k] for k in
                                             sim.CHECKPOINT_PARTICLES])
    pairs = gather_sorted(comm, st["pair_key"], *[st["pairs"][k] for k in
                                                  sim.CHECKPOINT_PAIRS])
    if comm.rank != 0:
        return None
    final, prev, tmp = paths(run_path)
    with h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["ranks"] = comm.size
        f.attrs["scene_text"] = sim.scene.text
        for k, v in sim.scene.flat().items():
            f.attrs["scene." + k] = v
        g = f.create_group("scalars")
        for k, v in st["scalars"].items():
            g.attrs[k] = v
        g = f.create_group("run")
        for k, v in run_info.items():
            g.attrs[k] = v
        f["cuts"] = st["cuts"]
        f["gid"] = parts[0]
        for k, v in zip(sim.CHECKPOINT_PARTICLES, parts[1:]):
            f["particles/" + k] = v
        f["pair_key"] = pairs[0].reshape(-1, 2).astype(np.int64)
        for k, v in zip(sim.CHECKPOINT_PAIRS, pairs[1:]):
            f["pairs/" + k] = v
        f.attrs["complete"] = True
    if fsync:
        _fsync(tmp)
    if os.path.exists(final):
        os.replace(final, prev)
    os.replace(tmp, final)
    if fsync:
        _fsync(os.path.dirname(os.path.abspath(final)), directory=True)
    return final


def _fsync(path: str, directory: bool = False) -> None:
    fd = os.open(path, os.O_RDONLY | (os.O_DIRECTORY if directory else 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def read_file(path: str) -> dict:
    """One checkpoint file as {'ranks', 'scene_text', 'scene' (flat), 'scalars', 'run',
    'cuts', 'gid', 'particles', 'pair_key', 'pairs'}. Raises CheckpointError."""
    try:
        with h5py.File(path, "r") as f:
            if not f.attrs.get("complete", False) or int(f.attrs.get("format", 0)) != FORMAT:
                raise CheckpointError(f"{path}: not a complete hpc-lfdem checkpoint "
                                      f"(format {FORMAT})")
            scene = {k[6:]: _py(v) for k, v in f.attrs.items() if k.startswith("scene.")}
            return {"ranks": int(f.attrs["ranks"]), "scene_text": str(f.attrs["scene_text"]),
                    "scene": scene,
                    "scalars": {k: float(v) for k, v in f["scalars"].attrs.items()},
                    "run": {k: _py(v) for k, v in f["run"].attrs.items()},
                    "cuts": f["cuts"][()], "gid": f["gid"][()],
                    "particles": {k: f["particles"][k][()] for k in f["particles"]},
                    "pair_key": f["pair_key"][()],
                    "pairs": {k: f["pairs"][k][()] for k in f["pairs"]}}
    except (OSError, KeyError) as exc:
        raise CheckpointError(f"{path}: cannot read the checkpoint ({exc})") from None


def latest(run_path: str) -> tuple[str, dict]:
    """The newest readable checkpoint of a run file: (path, content). Falls back to .prev
    when .ckpt is missing or damaged. Raises CheckpointError naming what was tried."""
    tried = []
    for p in paths(run_path)[:2]:
        if not os.path.exists(p):
            tried.append(f"{p} (missing)")
            continue
        try:
            return p, read_file(p)
        except CheckpointError as exc:
            tried.append(str(exc))
    raise CheckpointError(f"no checkpoint to resume {run_path} from: " + "; ".join(tried))


def _py(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    return v
