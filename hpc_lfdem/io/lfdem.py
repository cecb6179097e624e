"""Readers of LF-DEM's files (ryseto/LF_DEM, the layout of commit 00fa7cc and close versions),
for side-by-side runs and the differential tests: its configuration files, and its par_, int_
and data_ outputs (plain or gzipped); and the scene tables of the LF-DEM model those runs and
tests use.

LF-DEM's monolayer lies in its x–z plane (x flow, z gradient, y = 0 the vorticity axis); ours
in x–y. Positions and velocities map (x, z) → (x, y), and angular velocities ω_z = −ω_y(LF-DEM)
(its x, z, y frame is left-handed as seen from ours): under shear at γ̇ its ambient ω_y is
+γ̇/2, ours −γ̇/2.
"""
from __future__ import annotations

import gzip
import re
from dataclasses import dataclass, field

import numpy as np

_COLUMN = re.compile(r"^#\s*(\d+)(?:\s*-\s*(\d+))?\s*:\s*(.+?)\s*$")
_META = re.compile(r"^#\s*([A-Za-z][A-Za-z _]*?)\s+:\s+(\S+)\s*$")


@dataclass
class Output:
    """One LF-DEM output file: `header` ('# key value' lines before the columns), `columns`
    (name → slice of columns), `frames` (one per snapshot: its '# key : value' lines in `meta`
    and its rows in `data`, (rows, columns) float)."""
    header: dict[str, str] = field(default_factory=dict)
    columns: dict[str, slice] = field(default_factory=dict)
    frames: list[dict] = field(default_factory=list)

    def column(self, frame: int, prefix: str) -> np.ndarray:
        """The column(s) whose name starts with `prefix` (case-insensitive) in one frame."""
        for name, sl in self.columns.items():
            if name.lower().startswith(prefix.lower()):
                data = self.frames[frame]["data"]
                return data[:, sl] if sl.stop - sl.start > 1 else data[:, sl.start]
        raise KeyError(f"no column starting with {prefix!r}; columns: {list(self.columns)}")


def model_tables(mu: float) -> str:
    """The [lubrication], [contact] and [repulsion] tables of a scene in LF-DEM's model as
    the fixtures (tests/fixtures/lfdem/*/params.txt) and scripts/lfdem_inputs.py set it:
    tangential lubrication, δ = 1e-3, cutoff 0.5, kn = 1e4, kt = kn/2, normal dashpot
    τ = 1e-3, Coulomb μ_s = μ_d = mu, repulsion F0 = 1, λ = 0.05 (TOML text; the scene adds
    run.disp_max = 2e-3 for LF-DEM's disp_max)."""
    return f"""[lubrication]
model = "tangential"
delta = 1e-3
cutoff = 0.5
[contact]
kn = 1e4
kt = 5e3
mu = {mu!r}
relaxation_time = 1e-3
[repulsion]
F0 = 1.0
length = 0.05
"""


def _open(path: str):
    return gzip.open(path, "rt") if path.endswith(".gz") else open(path)


def read_output(path: str) -> Output:
    """Parse a par_, int_ or data_ file. A data_ file (no snapshot headers) is one frame."""
    out = Output()
    rows: list[list[float]] = []
    meta: dict[str, float] = {}

    def close():
        if rows or meta:
            width = min(len(r) for r in rows) if rows else 0
            data = np.array([r[:width] for r in rows], float).reshape(len(rows), width)
            out.frames.append({"meta": dict(meta), "data": data})

    with _open(path) as fh:
        for line in fh:
            s = line.strip()
            if not s:
                continue
            if s.startswith("#"):
                col, kv = _COLUMN.match(s), _META.match(s)
                if col:
                    lo = int(col.group(1)) - 1
                    hi = int(col.group(2)) if col.group(2) else lo + 1
                    out.columns[col.group(3)] = slice(lo, hi)
                elif kv:
                    if kv.group(1).strip() == "cumulated strain":   # a new snapshot
                        close()
                        rows, meta = [], {}
                    try:
                        meta[kv.group(1).strip()] = float(kv.group(2))
                    except ValueError:
                        pass
                else:
                    tok = s[1:].split(None, 1)
                    if len(tok) == 2 and not out.columns:
                        out.header[tok[0]] = tok[1]
                continue
            rows.append([float(x) for x in s.split()])
    close()
    return out


def read_conf(path: str) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """An LF-DEM configuration file (header '# np1 np2 vf lx ly lz vf1 vf2 disp', then one
    'x y z radius' line per particle): positions (N, 2) in our frame, radii (N,), box
    (Lx, Ly) = LF-DEM's (lx, lz)."""
    with _open(path) as fh:
        lines = [ln.split() for ln in fh if ln.strip()]
    try:
        head = [float(x) for x in lines[1] if x != "#"]
    except (IndexError, ValueError):
        head = []
    if not lines[0][0].startswith("#") or len(head) < 6:
        raise ValueError(f"{path}: expected the header '# np1 np2 vf lx ly lz vf1 vf2 disp' "
                         "and its line of values")
    body = np.array([[float(x) for x in ln[:4]] for ln in lines[2:]])
    return body[:, [0, 2]].copy(), body[:, 3].copy(), (head[3], head[5])


def par_frame(par: Output, k: int):
    """Frame k of a par_ file in our frame: positions (N, 2), radii (N,), total velocities
    (N, 3) = (U_x, U_y, ω_z)."""
    pos = par.column(k, "position")[:, [0, 2]]
    vel = par.column(k, "velocity")[:, [0, 2]]
    omega = -par.column(k, "angular velocity")[:, 1]
    return pos, par.column(k, "radius"), np.column_stack([vel, omega])


def set_histories(sim, i: np.ndarray, j: np.ndarray, xi: np.ndarray, state: np.ndarray) -> int:
    """Give the contacts (i, j) (global ids, LF-DEM's order) of a Simulation on one rank the
    tangential histories xi (M, 2), ours (x, y), LF-DEM's ξ of j relative to i, and the states
    (M,). Pairs the engine lists the other way round get −ξ. Returns how many were set; a
    contact missing from the pair list raises ValueError."""
    gi, gj = sim.gid_all[sim.pi], sim.gid_all[sim.pj]
    own = np.arange(len(sim.pi)) if sim.comm.size == 1 else np.flatnonzero(
        sim.pi < sim.n)
    where = {(int(a), int(b)): p for p, a, b in zip(own, gi[own], gj[own])}
    for a, b, x, st in zip(i, j, xi, state):
        p, sign = where.get((int(a), int(b))), 1.0
        if p is None:
            p, sign = where.get((int(b), int(a))), -1.0
        if p is None:
            raise ValueError(f"contact ({a}, {b}) is not in the pair list")
        sim.xi[p] = sign * np.asarray(x)
        sim.state[p] = st
    return len(i)
