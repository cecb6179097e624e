"""One state point side by side: an hpc_lfdem run file against LF-DEM's output of the same
state point.

    python scripts/compare_lfdem.py RUN.h5 LFDEM_DIR [--transient 1.0] [--blocks 10] [--out T]

LFDEM_DIR holds LF-DEM's files, with its own names (st_*.dat, int_*.dat, optional data_*.dat,
t_*.dat, params.txt) or the names of tests/fixtures/lfdem (st.dat.gz, int.dat.gz, params.txt);
plain or gzipped. Prints one table (hpc_lfdem, LF-DEM, difference in standard errors) and,
with --out, saves it. Everything is over strain ≥ transient, cut into --blocks equal strain
blocks; a value is the mean over the blocks and its error the standard error of the block
means (consecutive snapshots, 0.05 strain apart, are correlated; the blocks are taken long
enough to be roughly independent, which `--blocks` lets one check).

Rows:
- eta: η/η0 = σ Δt/Δγ per block (stress control: the time the block took).
- sigma_c/sigma, sigma_rep/sigma, N1/sigma, N2/sigma, Pi/sigma: time averages over a block of
  the contact-spring, repulsive parts of σ_xy, the normal stress differences and the 2-D
  particle pressure Π = −(σ_xx + σ_yy)/2, over σ (LF-DEM: st_ file, its "contact" group = our
  stress_contact: springs only, its dashpot group is in our stress_hydro; ours: time series).
- z (series): contact number 2 M/N, strain-weighted, from every step (ours) and from the
  data_ file's "contact number" (LF-DEM, every data output; needs data_).
- over the contact snapshots (ours: /snapshots; LF-DEM: int_ frames), frames in a block averaged:
  z; the sliding share (sliding / frictional contacts) and m_rig (bulk fraction of the
  (3,3) pebble game's rigid clusters, hpc_lfdem.rigidity.rigid_clusters, sliding contacts
  1 constraint, others 2), each two ways:
    'printed': from the contact state as written (state 3 = sliding);
    'at-limit': a contact is sliding when its spring sits on the Coulomb cone,
      |F_t,spring| ≥ (1 − tol) μ F_n,spring (LF-DEM: hp columns #21, #22-24, when present;
      ours: force_tangential, force_normal).
  LF-DEM ends every output interval with a zero-length step that re-tests the Coulomb limit
  at unchanged positions; a spring it has just clipped then compares with the limit at
  round-off and is printed as non-sliding about 2 times in 3, so its 'printed' sliding share
  and m_rig are biased (docs/validation.md). Ours prints the state of the last real step
  (after a landing too: the step of length 0 keeps the landing step's states), so for ours
  the two ways agree by construction. Rows 'at-limit, printed 2' and 'printed 3,
  off limit' count (over all frames) the contacts where the two ways disagree, and
  'at-limit shown as 3' is the share of the at-limit contacts printed sliding
  (LF-DEM: about 1/3; ours: 1).
- overlap q50/q90/q99/max: quantiles of the reduced overlap −h = −(2r/(a_i+a_j) − 2) of the
  contacts of a block's snapshots (LF-DEM int_ column 7; ours force_normal/(kn ((a_i+a_j)/2)²)).
- steps per strain (per block, mean ± se): ours, every step; LF-DEM's real steps, Σ Δt/dt over
  its data_ rows (its dt column is the mean length of the real steps since the previous output,
  the one clipped to the output included); 'steps/strain (all)': LF-DEM's own count from
  strain 1 in t_*.dat, the zero-length output steps included (only with --transient 1).
- wall/CPU s per strain over the window: ours from the run file's `wall` column, and wall and
  CPU from --ours-log; LF-DEM from LFDEM_DIR/stdout_stamped.txt when there is one, else (wall
  only, with --transient 1) t_*.dat's time_from_1. A stamped log has one line per stdout line
  of the run, 'WALL CPU LINE' (seconds since the start, user+sys CPU seconds of the process so
  far, the line; '#' lines skipped); the strain is read from LF-DEM's 'strain: X' and our
  progress lines 'strain X' (docs/validation.md says how the logs were made).
diff/σ = (ours − LF-DEM)/√(se_ours² + se_LF-DEM²); 'within 2σ' when |diff/σ| ≤ 2. Rows without
an error on both sides (counts, quantile maxima, costs) get no diff/σ.
"""
from __future__ import annotations

import argparse
import glob
import math
import os
import re
import sys

import h5py
import numpy as np

from hpc_lfdem.io.lfdem import read_output
from hpc_lfdem.rigidity import rigid_clusters

NAN = math.nan
QUANTILES = (0.5, 0.9, 0.99)


# ----------------------------------------------------------------------------- files
def find_file(folder: str, kind: str, required: bool = True) -> str | None:
    """LF-DEM's `kind` file in folder: kind_*.dat[.gz] (LF-DEM's names) or kind.dat[.gz]."""
    hits = sorted(set(glob.glob(os.path.join(folder, f"{kind}_*.dat")) +
                      glob.glob(os.path.join(folder, f"{kind}_*.dat.gz")) +
                      glob.glob(os.path.join(folder, f"{kind}.dat")) +
                      glob.glob(os.path.join(folder, f"{kind}.dat.gz"))))
    if len(hits) > 1:
        raise SystemExit(f"compare_lfdem: several {kind} files in {folder}: {hits}")
    if not hits:
        if required:
            raise SystemExit(f"compare_lfdem: no {kind}_*.dat or {kind}.dat[.gz] in {folder}")
        return None
    return hits[0]


def lfdem_mu(folder: str) -> float | None:
    """mu_dynamic (else mu_static) from the folder's params.txt, None without one."""
    path = os.path.join(folder, "params.txt")
    if not os.path.exists(path):
        return None
    text = re.sub(r"/\*.*?\*/", "", open(path).read(), flags=re.S)
    vals = dict(re.findall(r"(\w+)\s*=\s*([^;]+);", text))
    for key in ("mu_dynamic", "mu_static"):
        if key in vals:
            return float(re.match(r"[-+\d.eE]+", vals[key].strip()).group(0))
    return None


# ----------------------------------------------------------------------------- blocks
def block_edges(lo: float, hi: float, n_blocks: int) -> np.ndarray:
    return np.linspace(lo, hi, n_blocks + 1)


def mean_se(values) -> tuple[float, float]:
    """Mean and standard error of block values (NaN blocks dropped)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return NAN, NAN
    if len(v) == 1:
        return float(v[0]), NAN
    return float(v.mean()), float(v.std(ddof=1) / math.sqrt(len(v)))


class Series:
    """A time series as piecewise-constant quantities over strain intervals: interval k runs from
    strain s[k] to s[k+1] and lasts dt[k]; q[name][k] holds in it."""

    def __init__(self, s0: float, strain: np.ndarray, dt: np.ndarray, **q):
        self.s = np.concatenate([[s0], strain])            # interval boundaries
        self.dt = np.asarray(dt, float)
        self.q = {k: np.asarray(v, float) for k, v in q.items()}
        self.T = np.concatenate([[0.0], np.cumsum(self.dt)])  # time at each boundary

    def _cum(self, weight: np.ndarray, values: np.ndarray, edges: np.ndarray) -> np.ndarray:
        c = np.concatenate([[0.0], np.cumsum(weight * values)])
        return np.interp(edges, self.s, c)

    def eta(self, sigma: float, edges: np.ndarray) -> np.ndarray:
        t = np.interp(edges, self.s, self.T)
        return sigma * np.diff(t) / np.diff(edges)

    def time_average(self, name: str, edges: np.ndarray) -> np.ndarray:
        num = np.diff(self._cum(self.dt, self.q[name], edges))
        den = np.diff(np.interp(edges, self.s, self.T))
        return num / den

    def strain_average(self, name: str, edges: np.ndarray) -> np.ndarray:
        ds = np.diff(self.s)
        return np.diff(self._cum(ds, self.q[name], edges)) / np.diff(edges)


# ----------------------------------------------------------------------------- LF-DEM side
def lfdem_series(folder: str) -> tuple[Series, float]:
    """LF-DEM's st_ file (and data_ when present) as a Series; returns it and σ (its total
    σ_xz). Row k holds quantities at X_k, which the system keeps until row k+1."""
    st = read_output(find_file(folder, "st"))
    col = st.column
    time, strain, rate = col(0, "time"), col(0, "cumulated strain"), col(0, "shear rate")
    tot, con, rep = col(0, "total stress"), col(0, "contact stress"), col(0, "repulsion stress")
    # tensor order (xx, xy, xz, yz, yy, zz); x flow, z gradient, y vorticity
    xx, yy, zz = tot[:, 0], tot[:, 4], tot[:, 5]
    sigma = float(np.median(tot[:, 2]))
    q = dict(sigma_c=con[:-1, 2], sigma_rep=rep[:-1, 2], N1=(xx - zz)[:-1], N2=(zz - yy)[:-1],
             Pi=(-(xx + zz) / 2)[:-1])
    extra = {}
    data_path = find_file(folder, "data", required=False)
    if data_path:
        d = read_output(data_path)
        ds = d.column(0, "cumulated shear strain")
        if len(ds) == len(strain) and np.allclose(ds, strain, rtol=1e-5, atol=1e-9):
            q["z"] = d.column(0, "contact number")[:-1]
            dtm, dtime = d.column(0, "dt")[1:], np.diff(d.column(0, "time"))
            extra["steps"] = np.where(dtm > 0, dtime / np.where(dtm > 0, dtm, 1), 0.0)
    ser = Series(strain[0], strain[1:], np.diff(time), **q)
    ser.rate = rate
    ser.steps = extra.get("steps")     # real steps per interval (None without data_)
    return ser, sigma


def lfdem_frames(folder: str, mu: float, tol: float):
    """(N, frames, has_hp): frames are (strain, i, j, state, overlap −h, at_limit or None)."""
    path = find_file(folder, "int")
    out = read_output(path)
    n = int(out.header["np"]) if "np" in out.header else None
    names = [k.lower() for k in out.columns]
    has_hp = any(k.startswith("hp signed spring normal force") for k in names) and \
        any(k.startswith("hp spring tangential force") for k in names)
    frames = []
    for k, fr in enumerate(out.frames):
        strain = fr["meta"].get("cumulated strain", NAN)
        if fr["data"].size == 0:
            z = np.zeros(0)
            frames.append((strain, z.astype(int), z.astype(int), z.astype(int), z, None))
            continue
        state = out.column(k, "contact state").astype(np.int64)
        keep = state > 0
        i = out.column(k, "particle 1").astype(np.int64)[keep]
        j = out.column(k, "particle 2").astype(np.int64)[keep]
        gap = out.column(k, "dimensionless gap")[keep]
        at = None
        if has_hp:
            fn = out.column(k, "HP signed spring normal force")[keep]
            ft = np.linalg.norm(out.column(k, "HP spring tangential force")[keep], axis=1)
            at = (state[keep] >= 2) & (ft >= (1.0 - tol) * mu * fn) & (mu > 0)
        frames.append((strain, i, j, state[keep], -gap, at))
    if n is None:
        n = 1 + max((int(max(f[1].max(), f[2].max())) for f in frames if len(f[1])), default=0)
    return n, frames, has_hp


def lfdem_t_file(folder: str):
    """(time_from_1 s, timestep_from_1) from LF-DEM's t_*.dat, None if absent or empty."""
    path = find_file(folder, "t", required=False)
    if not path:
        return None
    rows = [ln.split() for ln in open(path) if ln.strip() and not ln.startswith("#")]
    if not rows or len(rows[0]) < 5:
        return None
    return float(rows[0][2]), float(rows[0][4])


def stamped_log(path: str, pattern: str):
    """(strain, wall, cpu) arrays from a 'wall cpu line' log (stdout_stamped.txt), taking the
    strain from each line by `pattern` (a regex with one group)."""
    s, w, c = [], [], []
    if not path or not os.path.exists(path):
        return None
    rx = re.compile(pattern)
    for line in open(path):
        if line.startswith("#"):
            continue
        parts = line.split(None, 2)
        if len(parts) < 3:
            continue
        m = rx.search(parts[2])
        if m:
            s.append(float(m.group(1)))
            w.append(float(parts[0]))
            c.append(float(parts[1]))
    if len(s) < 2:
        return None
    return np.array(s), np.array(w), np.array(c)


def window_rate(log, lo: float, hi: float):
    """(wall, cpu) seconds per strain between strains lo and hi of a stamped log."""
    if log is None:
        return NAN, NAN
    s, w, c = log
    hi = min(hi, s[-1])
    if hi <= lo or s[0] > lo:
        return NAN, NAN
    dw = np.interp(hi, s, w) - np.interp(lo, s, w)
    dc = np.interp(hi, s, c) - np.interp(lo, s, c)
    return dw / (hi - lo), dc / (hi - lo)


# ----------------------------------------------------------------------------- our side
def ours_series(path: str):
    with h5py.File(path, "r") as f:
        ts = {k: f["timeseries"][k][...] for k in f["timeseries"]}
        attrs = dict(f["scene"].attrs)
        n = int(attrs["particles.N"])
    s0 = float(ts["strain"][0] - ts["shear_rate"][0] * ts["dt"][0])
    q = dict(sigma_c=ts["stress_contact"], sigma_rep=ts["stress_repulsive"], N1=ts["N1"],
             N2=ts["N2"], Pi=ts["pressure"])
    # contact counts are at each step's end: they hold over the next step
    z = 2.0 * ts["n_contacts"] / n
    q["z"] = np.concatenate([[z[0]], z[:-1]])
    ser = Series(s0, ts["strain"], ts["dt"], **q)
    ser.steps = np.ones(len(ts["strain"]))
    ser.wall = np.concatenate([[0.0], ts["wall"]]) if "wall" in ts else None
    return ser, attrs, n


def ours_frames(path: str, mu: float, tol: float):
    frames = []
    with h5py.File(path, "r") as f:
        kn = float(f["scene"].attrs["contact.kn"])
        for name in sorted(f["snapshots"]):
            g = f["snapshots"][name]
            rad = g["radius"][...]
            i, j = g["contact_i"][...].astype(np.int64), g["contact_j"][...].astype(np.int64)
            state = g["contact_state"][...].astype(np.int64)
            fn, ft = g["force_normal"][...], np.abs(g["force_tangential"][...])
            ro = 0.5 * (rad[i] + rad[j])
            at = (state >= 2) & (ft >= (1.0 - tol) * mu * fn) & (mu > 0)
            frames.append((float(g.attrs["strain"]), i, j, state, fn / (kn * ro**2), at))
    return frames


# ----------------------------------------------------------------------------- statistics
def frame_stats(n: int, frames, edges: np.ndarray) -> dict:
    """Per-block means of the snapshot observables, then mean ± se over the blocks."""
    per = {"z": [], "sliding printed": [], "sliding at-limit": [], "m_rig printed": [],
           "m_rig at-limit": []}
    at_2 = at_3 = pr3_not_at = 0
    blk = []
    for strain, i, j, state, ov, at in frames:
        if strain < edges[0] - 1e-9 or strain > edges[-1] + 1e-9:
            continue
        b = min(max(int(np.searchsorted(edges, strain, side="right")) - 1, 0), len(edges) - 2)
        fric = state >= 2
        n_f = max(int(fric.sum()), 1)
        per["z"].append(2.0 * len(state) / n)
        printed = state == 3
        per["sliding printed"].append(float(printed.sum()) / n_f)
        per["m_rig printed"].append(rigid_clusters(n, i, j, printed | (state == 1)).m_rig)
        if at is not None:
            per["sliding at-limit"].append(float(at.sum()) / n_f)
            per["m_rig at-limit"].append(rigid_clusters(n, i, j, at | (state == 1)).m_rig)
            at_2 += int(np.sum(at & (state == 2)))
            at_3 += int(np.sum(at & printed))
            pr3_not_at += int(np.sum(printed & ~at))
        else:
            per["sliding at-limit"].append(NAN)
            per["m_rig at-limit"].append(NAN)
            at_2 = at_3 = pr3_not_at = None
        blk.append((b, ov))
    blocks = np.array([b for b, _ in blk], int)
    out = {}
    for key, vals in per.items():
        vals = np.asarray(vals, float)
        means = [vals[blocks == b].mean() if np.any(blocks == b) else NAN
                 for b in range(len(edges) - 1)]
        out[key] = mean_se(means)
    for q in QUANTILES:
        vals = []
        for b in range(len(edges) - 1):
            ov = [o for bb, o in blk if bb == b]
            ov = np.concatenate(ov) if ov else np.zeros(0)
            vals.append(np.quantile(ov, q) if len(ov) else NAN)
        out[f"overlap q{round(q * 100)}"] = mean_se(vals)
    allov = [o for _, o in blk if len(o)]
    out["overlap max"] = (float(np.concatenate(allov).max()) if allov else NAN, NAN)
    out["frames"] = (float(len(blk)), NAN)
    known = at_2 is not None and blk
    # contacts at the Coulomb limit printed as non-sliding, printed sliding off the limit
    # (both summed over the frames), and the share of the at-limit ones printed sliding
    out["at-limit, printed 2"] = (float(at_2) if known else NAN, NAN)
    out["printed 3, off limit"] = (float(pr3_not_at) if known else NAN, NAN)
    out["at-limit shown as 3"] = (at_3 / (at_2 + at_3) if known and at_2 + at_3 else NAN,
                                         NAN)
    return out


def series_stats(ser: Series, sigma: float, edges: np.ndarray) -> dict:
    out = {"eta": mean_se(ser.eta(sigma, edges))}
    for name, key in (("sigma_c", "sigma_c/sigma"), ("sigma_rep", "sigma_rep/sigma"),
                      ("N1", "N1/sigma"), ("N2", "N2/sigma"), ("Pi", "Pi/sigma")):
        out[key] = mean_se(ser.time_average(name, edges) / sigma)
    if "z" in ser.q:
        out["z (series)"] = mean_se(ser.strain_average("z", edges))
    return out


def window(ser: Series, transient: float, n_blocks: int) -> np.ndarray:
    return block_edges(transient, float(ser.s[-1]), n_blocks)


def count_in(ser: Series, values: np.ndarray, lo: float, hi: float) -> float:
    """Σ values over the intervals that end in (lo, hi]."""
    ends = ser.s[1:]
    sel = (ends > lo + 1e-12) & (ends <= hi + 1e-12)
    return float(np.sum(values[sel]))


def steps_per_strain(ser: Series, edges: np.ndarray) -> tuple[float, float]:
    """Steps per strain unit in each block (steps whose interval ends in it): mean ± se."""
    if ser.steps is None:
        return NAN, NAN
    per = [count_in(ser, ser.steps, lo, hi) / (hi - lo) for lo, hi in zip(edges[:-1], edges[1:])]
    return mean_se(per)


# ----------------------------------------------------------------------------- main
def collect(run: str, folder: str, transient: float, n_blocks: int, tol: float,
            ours_log: str | None):
    ser_o, attrs, n_o = ours_series(run)
    sigma = float(attrs["flow.stress"])
    mu_o = float(attrs.get("contact.mu", 0.0))
    ser_l, sigma_l = lfdem_series(folder)
    if abs(sigma_l - sigma) > 1e-6 * sigma:
        raise SystemExit(f"compare_lfdem: σ differs (run {sigma}, LF-DEM {sigma_l})")
    mu_l = lfdem_mu(folder)
    notes = []
    if mu_l is None:
        mu_l = mu_o
        notes.append(f"LF-DEM mu not found (no params.txt): the run's mu = {mu_o} is used")
    elif abs(mu_l - mu_o) > 1e-12:
        notes.append(f"WARNING: mu differs: run {mu_o}, LF-DEM {mu_l}")
    n_l, fr_l, has_hp = lfdem_frames(folder, mu_l, tol)
    if n_l != n_o:
        raise SystemExit(f"compare_lfdem: N differs (run {n_o}, LF-DEM {n_l})")
    fr_o = ours_frames(run, mu_o, tol)
    e_o, e_l = window(ser_o, transient, n_blocks), window(ser_l, transient, n_blocks)
    if e_o[-1] <= transient or e_l[-1] <= transient:
        raise SystemExit(f"compare_lfdem: a run ends before the transient ({transient}): "
                         f"run {e_o[-1]:.4g}, LF-DEM {e_l[-1]:.4g}")
    mine = series_stats(ser_o, sigma, e_o)
    ref = series_stats(ser_l, sigma, e_l)
    mine.update(frame_stats(n_o, fr_o, e_o))
    ref.update(frame_stats(n_l, fr_l, e_l))
    if not has_hp:
        notes.append("LF-DEM int file without hp columns: no at-limit statistics for LF-DEM")
    # cost
    span_o = e_o[-1] - e_o[0]
    mine["steps per strain"] = steps_per_strain(ser_o, e_o)
    ref["steps per strain"] = steps_per_strain(ser_l, e_l)
    tfile = lfdem_t_file(folder)
    s1 = ser_l.s[ser_l.s > 1.0]
    if tfile and abs(transient - 1.0) < 1e-12 and len(s1):
        ref["steps/strain (all)"] = (tfile[1] / (e_l[-1] - s1[0]), NAN)
    if ser_o.wall is not None:
        w = np.interp([e_o[0], e_o[-1]], ser_o.s, ser_o.wall)
        mine["wall s per strain"] = ((w[1] - w[0]) / span_o, NAN)
    if ours_log:
        wl, cp = window_rate(stamped_log(ours_log, r"^strain\s+([-\d.eE+]+)"), e_o[0], e_o[-1])
        mine["wall s/strain (log)"] = (wl, NAN)
        mine["CPU s per strain"] = (cp, NAN)
    log = stamped_log(os.path.join(folder, "stdout_stamped.txt"), r"strain:\s*([-\d.eE+]+)")
    if log is not None:
        wl, cp = window_rate(log, e_l[0], e_l[-1])
        ref["wall s per strain"] = (wl, NAN)
        ref["CPU s per strain"] = (cp, NAN)
    elif tfile and abs(transient - 1.0) < 1e-12 and len(s1):
        ref["wall s per strain"] = (tfile[0] / (e_l[-1] - s1[0]), NAN)
    head = [f"# hpc_lfdem: {os.path.abspath(run)}",
            f"# LF-DEM:    {os.path.abspath(folder)}",
            f"# sigma = {sigma:g}, mu = {mu_o:g} (LF-DEM {mu_l:g}), N = {n_o}; strain window "
            f"{e_o[0]:g}-{e_o[-1]:.4g} (ours), {e_l[0]:g}-{e_l[-1]:.4g} (LF-DEM), "
            f"{n_blocks} blocks; at-limit tolerance {tol:g}"]
    head += [f"# {t}" for t in notes]
    return head, mine, ref


def fmt(v: float, e: float) -> str:
    if math.isnan(v):
        return "-"
    if math.isnan(e):
        return f"{v:.5g}"
    return f"{v:.4g} ± {e:.2g}"


def table(head, mine, ref) -> str:
    keys = list(mine) + [k for k in ref if k not in mine]
    lines = list(head)
    lines.append(f"{'observable':<22} {'hpc_lfdem':>21} {'LF-DEM':>21} {'diff/σ':>7}")
    for key in keys:
        m, sm = mine.get(key, (NAN, NAN))
        r, sr = ref.get(key, (NAN, NAN))
        ok = not any(math.isnan(x) for x in (m, sm, r, sr))
        d = (m - r) / math.hypot(sm, sr) if ok and math.hypot(sm, sr) > 0 else NAN
        lines.append(f"{key:<22} {fmt(m, sm):>21} {fmt(r, sr):>21} "
                     f"{'' if math.isnan(d) else f'{d:+.1f}':>7}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", help="hpc_lfdem run file (.h5)")
    ap.add_argument("lfdem_dir", help="folder of LF-DEM's output files")
    ap.add_argument("--transient", type=float, default=1.0, help="strain discarded (1)")
    ap.add_argument("--blocks", type=int, default=10, help="strain blocks for the errors (10)")
    ap.add_argument("--tol", type=float, default=1e-9,
                    help="at-limit: |F_t| >= (1 - tol) mu F_n (1e-9)")
    ap.add_argument("--ours-log", help="stamped stdout of our run ('wall cpu line'), for CPU")
    ap.add_argument("--out", help="also write the table to this file")
    a = ap.parse_args(argv)
    if a.blocks < 2:
        ap.error("--blocks must be at least 2")
    head, mine, ref = collect(a.run, a.lfdem_dir, a.transient, a.blocks, a.tol, a.ours_log)
    text = table(head, mine, ref)
    print(text)
    if a.out:
        with open(a.out, "w") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
