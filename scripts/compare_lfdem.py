"""One state point side by side: an hpc_lfdem run file against LF-DEM's output of the same
state point (its data_*.dat time series and int_*.dat contact snapshots).

    python scripts/compare_lfdem.py RUN.h5 LFDEM_OUTPUT_DIR [--transient 1.0] [--blocks 10]

Prints one table (ours, LF-DEM, difference in standard errors) and, with --out, saves it.
Over strain ≥ transient:
- η/η0 = σ Δt/Δγ per strain block (the stress-controlled viscosity), mean ± its standard
  error over the blocks;
- over the contact snapshots (ours: /snapshots; LF-DEM: int file frames): contact number
  z = 2 M/N, the sliding share of frictional contacts, m_rig from our pebble game on both,
  and overlap quantiles; errors are standard errors over snapshot blocks (a snapshot every
  0.05 strain is correlated with the next);
- steps per strain unit and wall seconds per strain unit (ours from the run file's `dt` and
  `wall` columns; LF-DEM's steps from its dt column, an estimate since it prints dt only at
  its output times, and its wall time from a `/usr/bin/time -v` log time_v.txt in the
  directory if there is one).
A difference is 'within 2σ' when |ours − LF-DEM| ≤ 2 √(se_ours² + se_lfdem²).
"""
from __future__ import annotations

import argparse
import glob
import gzip
import math
import os
import re
import sys

import h5py
import numpy as np

from hpc_lfdem.rigidity import rigid_clusters
from hpc_lfdem.rigidity.lfdem import read_int_file


def _open(path):
    return gzip.open(path, "rt") if path.endswith(".gz") else open(path)


def _one(folder, prefix):
    hits = sorted(glob.glob(os.path.join(folder, f"{prefix}_*.dat*")))
    if not hits:
        raise SystemExit(f"compare_lfdem: no {prefix}_*.dat in {folder}")
    return hits[0]


def lfdem_data(folder):
    """LF-DEM's data file as a dict of columns by name ('#k: name' headers)."""
    path = _one(folder, "data")
    names, rows = {}, []
    with _open(path) as fh:
        for line in fh:
            m = re.match(r"^#\s*(\d+)(?:-\d+)?\s*:\s*(.+)$", line)
            if m:
                names[m.group(2).strip()] = int(m.group(1)) - 1
            elif line.strip() and not line.startswith("#"):
                rows.append([float(x) for x in line.split()])
    width = min(len(r) for r in rows)
    arr = np.array([r[:width] for r in rows])
    return {k: arr[:, c] for k, c in names.items() if c < width}


def lfdem_contacts(folder, transient):
    """Per int-file frame past the transient: (strain, i, j, state, overlap/a)."""
    path = _one(folder, "int")
    n, snaps = read_int_file(path)
    out = []
    frame = -1
    # read_int_file keeps labels and states; the gap and the radii are read here
    gaps = _int_gaps(path)
    radii = _par_radii(folder)
    for s in snaps:
        frame += 1
        if s["strain"] < transient:
            continue
        i, j = s["i"], s["j"]
        st = gaps[frame]
        state, gap = st[:, 0], st[:, 1]
        keep = state > 0
        ro = 0.5 * (radii[i] + radii[j])
        out.append((s["strain"], i, j, state[keep], -gap[keep] * ro))
    return n, out


def _int_gaps(path):
    """(state, dimensionless gap) per contact row of each frame, in file order."""
    frames, cur = [], None
    state_col = gap_col = None
    with _open(path) as fh:
        for line in fh:
            m = re.match(r"^#\s*(\d+)(?:-\d+)?\s*:\s*(.+)$", line)
            if m:
                name = m.group(2).lower()
                if name.startswith("contact state"):
                    state_col = int(m.group(1)) - 1
                if name.startswith("dimensionless gap"):
                    gap_col = int(m.group(1)) - 1
                continue
            if line.startswith("# cumulated strain") or (
                    line.startswith("#") and re.match(r"^#\s*[-\d.eE+]+\s+[-\d.eE+]+", line)):
                cur = []
                frames.append(cur)
                continue
            if line.startswith("#") or not line.strip():
                continue
            t = line.split()
            cur.append((float(t[state_col]), float(t[gap_col])))
    return [np.array(f).reshape(-1, 2)[np.array(f).reshape(-1, 2)[:, 0] > 0] for f in frames]


def _par_radii(folder):
    path = _one(folder, "par")
    rad = {}
    with _open(path) as fh:
        for line in fh:
            if line.startswith("# cumulated strain") and rad:
                break
            if line.startswith("#") or not line.strip():
                continue
            t = line.split()
            rad[int(t[0])] = float(t[1])
    return np.array([rad[k] for k in range(len(rad))])


def blocks_mean(values, n_blocks):
    """Mean and standard error of `values` over n_blocks consecutive blocks."""
    v = np.asarray(values, float)
    if len(v) < 2:
        return (float(v.mean()) if len(v) else math.nan), math.nan
    nb = max(2, min(n_blocks, len(v)))
    parts = np.array_split(v, nb)
    means = np.array([p.mean() for p in parts])
    return float(v.mean()), float(means.std(ddof=1) / math.sqrt(nb))


def viscosity_blocks(strain, time, stress, transient, n_blocks):
    """η = σ Δt/Δγ over n_blocks equal strain blocks from the transient on: mean, se."""
    keep = strain >= transient
    s, t = strain[keep], time[keep]
    if len(s) < 2:
        return math.nan, math.nan
    edges = np.linspace(s[0], s[-1], n_blocks + 1)
    ti = np.interp(edges, s, t)
    eta = stress * np.diff(ti) / np.diff(edges)
    return float(eta.mean()), float(eta.std(ddof=1) / math.sqrt(n_blocks))


def network_stats(n, frames, n_blocks):
    """z, sliding share, m_rig, overlap quantiles over frames (strain, i, j, state, overlap)."""
    z, slide, mrig, overlaps = [], [], [], []
    for _, i, j, state, ov in frames:
        fric = (state == 2) | (state == 3)
        z.append(2.0 * len(state) / n)
        slide.append(np.sum(state == 3) / max(np.sum(fric), 1))
        rc = rigid_clusters(n, i[:len(state)], j[:len(state)], state == 3)
        mrig.append(rc.m_rig)
        overlaps.append(ov)
    ov = np.concatenate(overlaps) if overlaps else np.zeros(0)
    q = np.quantile(ov, [0.5, 0.9, 0.99]) if len(ov) else [math.nan] * 3
    return {"z": blocks_mean(z, n_blocks), "sliding share": blocks_mean(slide, n_blocks),
            "m_rig": blocks_mean(mrig, n_blocks), "overlap median": (q[0], math.nan),
            "overlap 90%": (q[1], math.nan), "overlap 99%": (q[2], math.nan),
            "frames": (len(frames), math.nan)}


def ours(path, transient, n_blocks):
    with h5py.File(path, "r") as f:
        ts = {k: f["timeseries"][k][...] for k in f["timeseries"]}
        sigma = float(f["scene"].attrs["flow.stress"])
        n = int(f["scene"].attrs["particles.N"])
        rad = None
        frames = []
        for name in sorted(f["snapshots"]):
            g = f["snapshots"][name]
            if g.attrs["strain"] < transient:
                continue
            rad = g["radius"][...] if rad is None else rad
            i, j = g["contact_i"][...], g["contact_j"][...]
            state = g["contact_state"][...].astype(np.int64)
            kn = float(f["scene"].attrs["contact.kn"])
            ov = g["force_normal"][...] / (kn * 0.5 * (rad[i] + rad[j]))
            frames.append((g.attrs["strain"], i, j, state, ov))
    out = {"eta": viscosity_blocks(ts["strain"], ts["time"], sigma, transient, n_blocks)}
    out.update(network_stats(n, frames, n_blocks))
    keep = ts["strain"] >= transient
    span = ts["strain"][keep][-1] - ts["strain"][keep][0]
    out["steps per strain"] = (keep.sum() / span, math.nan)
    if "wall" in ts:
        out["wall s per strain"] = ((ts["wall"][keep][-1] - ts["wall"][keep][0]) / span,
                                    math.nan)
    return n, out


def lfdem(folder, transient, n_blocks, sigma):
    d = lfdem_data(folder)
    strain, time = d["cumulated shear strain"], d["time"]
    n, frames = lfdem_contacts(folder, transient)
    out = {"eta": viscosity_blocks(strain, time, sigma, transient, n_blocks)}
    out.update(network_stats(n, frames, n_blocks))
    keep = strain >= transient
    # steps over the window: Σ Δγ / (γ̇ dt), dt and γ̇ as printed at each output
    ds = np.diff(strain[keep])
    rate_dt = (d["shear rate"] * d["dt"])[keep][1:]
    span = strain[keep][-1] - strain[keep][0]
    out["steps per strain"] = (float(np.sum(ds / rate_dt)) / span, math.nan)
    log = os.path.join(folder, "time_v.txt")
    if os.path.exists(log):
        m = re.search(r"Elapsed \(wall clock\) time.*: (?:(\d+):)?(\d+):([\d.]+)", open(log).read())
        if m:
            wall = int(m.group(1) or 0) * 3600 + int(m.group(2)) * 60 + float(m.group(3))
            total = strain[-1] - strain[0]
            out["wall s per strain"] = (wall / total, math.nan)
    return n, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run")
    ap.add_argument("lfdem_dir")
    ap.add_argument("--transient", type=float, default=1.0, help="strain discarded")
    ap.add_argument("--blocks", type=int, default=10, help="blocks for the standard errors")
    ap.add_argument("--out", help="also write the table to this file")
    a = ap.parse_args(argv)
    n1, mine = ours(a.run, a.transient, a.blocks)
    with h5py.File(a.run, "r") as f:
        sigma = float(f["scene"].attrs["flow.stress"])
    n2, ref = lfdem(a.lfdem_dir, a.transient, a.blocks, sigma)
    if n1 != n2:
        print(f"compare_lfdem: N differs (run {n1}, LF-DEM {n2})", file=sys.stderr)
        return 2
    lines = [f"# {a.run} against {a.lfdem_dir}, strain >= {a.transient}, {a.blocks} blocks",
             f"{'observable':<20} {'hpc_lfdem':>22} {'LF-DEM':>22} {'diff/σ':>8}"]
    for key in mine:
        m, sm = mine[key]
        r, sr = ref.get(key, (math.nan, math.nan))
        err = math.sqrt((0 if math.isnan(sm) else sm**2) + (0 if math.isnan(sr) else sr**2))
        z = (m - r) / err if err > 0 and not math.isnan(sm) else math.nan
        fmt = lambda v, e: f"{v:.4g}" + ("" if math.isnan(e) else f" ± {e:.2g}")  # noqa: E731
        lines.append(f"{key:<20} {fmt(m, sm):>22} {fmt(r, sr):>22} "
                     f"{'' if math.isnan(z) else f'{z:+.1f}':>8}")
    text = "\n".join(lines)
    print(text)
    if a.out:
        with open(a.out, "w") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
