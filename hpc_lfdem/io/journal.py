"""Crash-safe write sessions on an HDF5 file: a kill -9 at any moment leaves the file as one
session left it, or a journal from which `recover` finishes the last session.

HDF5 updates its metadata (superblock, object headers, B-trees, heaps) in place, in no
particular order, when a file is flushed or closed; a process killed in the middle leaves a
file that may not open. Here h5py writes through a Python file object (h5py's `fileobj`
driver) that keeps every write in memory until HDF5 has closed the file (so HDF5 never sees
a failing write). Then the writes beyond the file's size at the session's start (new space,
which the previous state does not reference) go to the file; the writes below it go to
RUN.h5.journal (written aside and renamed, so it exists only complete), then into the file,
and the journal is removed. A kill before the rename leaves the previous state (plus unused
bytes past its end, which HDF5 ignores); a kill after it leaves a journal that `recover`
replays (idempotent). The file is fsynced before the journal is renamed and before it is
removed, so this also holds across a power loss.
"""
import io
import os
import struct
import zlib

import h5py

SUFFIX = ".journal"
MAGIC = b"hpc-lfdem journal 1\n"
_OP = struct.Struct("<cQQ")          # kind (b"w" write, b"t" truncate), offset or size, length


class _Overlay(io.RawIOBase):
    """The file as HDF5 sees it during a session: the file with the session's writes on
    top, held in two lists of (kind, offset or size, bytes): `new` (beyond `base`, the size
    at the start) and `kept` (below it, and everything after a truncation below it)."""

    def __init__(self, fd: int):
        super().__init__()
        self.fd, self.pos = fd, 0
        self.base = self.size = os.fstat(fd).st_size
        self.new: list[tuple[bytes, int, bytes]] = []
        self.kept: list[tuple[bytes, int, bytes]] = []
        self.all_kept = False        # after a truncation below base every later write is kept
        self.dead = False            # session over or given up: later writes are dropped

    def readable(self):
        return True

    def writable(self):
        return True

    def seekable(self):
        return True

    def seek(self, offset, whence=0):
        self.pos = offset if whence == 0 else self.pos + offset if whence == 1 \
            else self.size + offset
        return self.pos

    def tell(self):
        return self.pos

    def readinto(self, buf):
        n, o = len(buf), self.pos
        data = bytearray(os.pread(self.fd, n, o).ljust(n, b"\0") if self.fd >= 0 else n)
        for kind, at, blob in self.new + self.kept:     # in order: later writes win
            if kind == b"w" and at < o + n and at + len(blob) > o:
                lo, hi = max(at, o), min(at + len(blob), o + n)
                data[lo - o:hi - o] = blob[lo - at:hi - at]
        buf[:n] = data
        self.pos += n
        return n

    def write(self, buf):
        data, o = bytes(buf), self.pos
        if not self.dead:
            cut = len(data) if self.all_kept else max(0, min(len(data), self.base - o))
            if cut:
                self.kept.append((b"w", o, data[:cut]))
            if cut < len(data):
                self.new.append((b"w", o + cut, data[cut:]))
        self.pos += len(data)
        self.size = max(self.size, self.pos)
        return len(data)

    def truncate(self, size=None):
        size = self.pos if size is None else size
        if not self.dead:
            self.all_kept = self.all_kept or size < self.base
            (self.kept if self.all_kept else self.new).append((b"t", size, b""))
        self.size = size
        return size

    def flush(self):
        pass


def _apply(fd: int, ops) -> None:
    for kind, at, blob in ops:
        if kind == b"w":
            os.pwrite(fd, blob, at)
        else:
            os.ftruncate(fd, at)
    os.fsync(fd)


def _encode(ops) -> bytes:
    parts = [MAGIC]
    for kind, at, blob in ops:
        parts += [_OP.pack(kind, at, len(blob)), blob]
    body = b"".join(parts)
    return body + _OP.pack(b"e", len(ops), zlib.crc32(body))


def _decode(raw: bytes):
    """The ops of a journal, or None when it is not a complete one."""
    if not raw.startswith(MAGIC) or len(raw) < len(MAGIC) + _OP.size:
        return None
    body, tail = raw[:-_OP.size], raw[-_OP.size:]
    kind, count, crc = _OP.unpack(tail)
    if kind != b"e" or zlib.crc32(body) != crc:
        return None
    ops, at = [], len(MAGIC)
    while at < len(body):
        k, off, n = _OP.unpack_from(body, at)
        at += _OP.size
        ops.append((k, off, body[at:at + n]))
        at += n
    return ops if len(ops) == count else None


def recover(path: str) -> bool:
    """Finish the last write session of `path` if it was cut after its journal was complete
    (replay the journal), and drop the remains of one cut before. Only when no writer is
    running on the file. Returns True when a journal was replayed."""
    j = path + SUFFIX
    if os.path.exists(j + ".tmp"):
        os.remove(j + ".tmp")
    if not os.path.exists(j):
        return False
    with open(j, "rb") as fh:
        ops = _decode(fh.read())
    if ops is not None:
        fd = os.open(path, os.O_RDWR)
        try:
            _apply(fd, ops)
        finally:
            os.close(fd)
    os.remove(j)
    return ops is not None


class Session:
    """`with Session(path) as f:` f is an h5py.File (r+) whose changes reach the file all
    together at the end of the block, or (on an exception) not at all."""

    def __init__(self, path: str):
        self.path = path

    def __enter__(self) -> h5py.File:
        recover(self.path)
        self.fd = os.open(self.path, os.O_RDWR)
        self.overlay = _Overlay(self.fd)
        try:
            self.file = h5py.File(self.overlay, "r+")
        except BaseException:
            os.close(self.fd)
            raise
        return self.file

    def __exit__(self, exc_type, exc, tb) -> bool:
        try:
            if exc_type is None:
                self.file.close()       # HDF5 writes everything, into the overlay
                self._commit()
        finally:
            # given up (or done): HDF5 may still hold the file and write it, now or at exit;
            # those writes are dropped, so that it can let go of it
            self.overlay.dead = True
            if self.file.id.valid:
                try:
                    self.file.close()
                except Exception:      # noqa: BLE001 - nothing more can reach the file
                    pass
            os.close(self.fd)
            self.overlay.fd = -1
        return False

    def _commit(self) -> None:
        _apply(self.fd, self.overlay.new)    # new space first: the journal refers to it
        ops = self.overlay.kept
        if not ops:
            return
        j = self.path + SUFFIX
        fd = os.open(j + ".tmp", os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            data = memoryview(_encode(ops))
            while data:
                data = data[os.write(fd, data):]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(j + ".tmp", j)       # from here on the session is done (recover)
        _fsync_dir(j)
        _apply(self.fd, ops)
        os.remove(j)


def _fsync_dir(path: str) -> None:
    fd = os.open(os.path.dirname(os.path.abspath(path)), os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
