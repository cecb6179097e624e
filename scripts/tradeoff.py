"""Speed against accuracy: one knob at a time, every variant from the same steady state.

Protocol (issue "Accuracy"):
1. A transient at default settings (run.strain = --transient-strain) from a fresh packing; its
   last snapshot goes to STATE.npz with position, radius, box = (Lx, Ly) and shear_shift (the
   Lees–Edwards shift, which io/runfile.read_shift takes from an .npz).
2. Every variant starts from STATE.npz (`particles.init_file`; contact histories start empty)
   and runs `hpc-lfdem run` as a subprocess (this Python, `-m hpc_lfdem.cli`) to --strain, in
   rounds of --chunk strain (`--resume`, bit for bit), the variants taken in turn within each
   round so that the machine's load is shared among them. The table and the plot are written
   after every round, so a stop loses at most one round.
3. From each run file (h5py): rows with strain >= --discard are cut into --blocks equal blocks
   in strain. Per block: η/η0 = σ Δt/Δγ, z = 2⟨n_contacts⟩/N and the sliding share
   ⟨n_sliding⟩/⟨n_contacts⟩ (strain-weighted over the steps), f_rig = mean m_rig over the
   block's snapshots (hpc_lfdem.rigidity.rigid_clusters on the snapshot's contacts, bonds
   from contact_state: 3 = sliding). Value = over the whole window (η) or mean of the block
   means; error bar = standard error of the block means. A variant's difference from the
   reference variant, d ± sqrt(e² + e_ref²), is "within error" when |d| is below that bar.
   Cost: wall seconds per strain unit inside the run loop (the run file's `wall` column, the
   first row of each round, which carries the process start, left out), steps per strain.
   Overlap: the largest max_overlap of the rows and the mean overlap of the snapshots'
   contacts.
4. Snapshot interval rows ("snap=X") are not runs: they subsample the reference run's
   snapshots (taken every --snapshot-every) and give the f_rig error bar that interval
   leaves; their cost column is the reference's plus the measured output cost per strain
   (snapshot write with its extra solve, and the pebble game) at that interval.

    nice python scripts/tradeoff.py --state a --strain 0.5 --chunk 0.25
    nice python scripts/tradeoff.py --state b --strain 0.5 --variants ref default fast ...

Timing is wall-clock on whatever machine runs it: say what else ran (the table records the
load average of every round).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time

import h5py
import numpy as np

STATES = {
    # name: (phi, stress, transient strain, variant strain)
    "a": dict(phi=0.78, stress=100.0, transient=1.0, strain=1.0),
    "b": dict(phi=0.72, stress=100.0, transient=1.0, strain=0.5),
}

# name -> (knob, --set overrides); "ref" is the converged reference
VARIANTS = {
    "ref": ("disp_max", ["run.disp_max=5e-4"]),
    "default": ("disp_max", []),
    "fast": ("disp_max", ["run.disp_max=5e-3"]),
    "disp=1e-3": ("disp_max", ["run.disp_max=1e-3"]),
    "disp=1e-2": ("disp_max", ["run.disp_max=1e-2"]),
    "implicit": ("scheme", ["run.scheme=implicit"]),
    "kn=3e3": ("kn", ["contact.kn=3e3", "contact.kt=1.5e3"]),
    "kn=3e4": ("kn", ["contact.kn=3e4", "contact.kt=1.5e4"]),
    "delta=1e-2": ("lub.delta", ["lubrication.delta=1e-2"]),
    "cutoff=0.25": ("lub.cutoff", ["lubrication.cutoff=0.25"]),
    "coulomb=step": ("coulomb_limit", ["run.scheme=implicit", "contact.coulomb_limit=step"]),
    "midpoint": ("integrator", ["run.integrator=midpoint"]),
    "cg-jacobi": ("solver", ["solver.options=-ksp_type cg -pc_type jacobi -ksp_rtol 1e-8"]),
    "cg-hypre": ("solver", ["solver.options=-ksp_type cg -pc_type hypre -ksp_rtol 1e-8"]),
    "preset:fast": ("preset", ["run.accuracy=fast"]),
    "preset:default": ("preset", ["run.accuracy=default"]),
    "preset:accurate": ("preset", ["run.accuracy=accurate"]),
}
# the presets only set run.disp_max (scene.PRESETS): their rows are these runs, not new ones
PRESET_OF = {"preset:fast": "fast", "preset:default": "default", "preset:accurate": "ref"}
DEFAULT_ORDER = ["ref", "default", "fast", "disp=1e-3", "disp=1e-2", "implicit", "kn=3e3",
                 "kn=3e4", "delta=1e-2", "cutoff=0.25", "midpoint", "coulomb=step",
                 "cg-jacobi", "cg-hypre"]
SNAP_INTERVALS = (0.05, 0.2)


def base_sets(args) -> list[str]:
    return [f"particles.N={args.N}", f"particles.phi={args.phi}", f"flow.stress={args.stress}",
            f"contact.mu={args.mu}", f"particles.seed={args.seed}",
            "run.progress_every=1e9", "run.checkpoint_seconds=0"]


def env() -> dict:
    """The runs use the hpc_lfdem this script imports (`-P` keeps the working directory off
    sys.path, where `python -m` would put it first), with one BLAS/OpenMP thread."""
    import hpc_lfdem
    root = os.path.dirname(os.path.dirname(os.path.abspath(hpc_lfdem.__file__)))
    path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)
    return dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", PYTHONPATH=path)


def hpc(cmd: list[str], log: str) -> tuple[int, str]:
    """One `hpc-lfdem run` as a subprocess; returns (exit code, last stderr line)."""
    full = [sys.executable, "-P", "-m", "hpc_lfdem.cli", "run", "--quiet", *cmd]
    with open(log, "a") as fh:
        fh.write("$ " + " ".join(full) + "\n")
        fh.flush()
        out = subprocess.run(full, env=env(), stdout=fh, stderr=subprocess.PIPE, text=True)
        fh.write(out.stderr)
    lines = [x for x in out.stderr.strip().splitlines() if x.strip()]
    return out.returncode, (lines[-1] if lines else "")


def sets_args(sets: list[str]) -> list[str]:
    out = []
    for s in sets:
        out += ["--set", s]
    return out


def make_state(args, work: str, log: str) -> str:
    """Transient at default settings, then its last snapshot as STATE.npz."""
    npz = os.path.join(work, "state.npz")
    if os.path.exists(npz):
        return npz
    run = os.path.join(work, "transient.h5")
    done = False
    if os.path.exists(run):
        with h5py.File(run, "r") as f:
            done = f.attrs.get("status") == "finished"
    if not done:
        code, msg = hpc([*sets_args(base_sets(args) + [f"run.strain={args.transient_strain}"]),
                         "-o", run, "--overwrite"], log)
        if code != 0:
            sys.exit(f"transient failed ({code}): {msg}")
    with h5py.File(run, "r") as f:
        last = f["snapshots"][sorted(f["snapshots"])[-1]]
        pos, rad = last["position"][...], last["radius"][...]
        shift = float(last.attrs["shear_shift"])
        strain = float(last.attrs["strain"])
        box = np.array([f["box"].attrs["Lx"], f["box"].attrs["Ly"]])
    np.savez(npz, position=pos, radius=rad, box=box, shear_shift=shift)
    print(f"state: {npz} from {run} at strain {strain:.4f}, Lees–Edwards shift {shift:.6g} "
          f"(box {box[0]:.4f} x {box[1]:.4f})", flush=True)
    return npz


# ---------------------------------------------------------------- analysis

def block_stats(x: np.ndarray, s: np.ndarray, edges: np.ndarray,
                w: np.ndarray | None = None) -> tuple[float, float, int]:
    """Mean of the block means of samples x at strains s, standard error of the block means,
    number of non-empty blocks (w: weights within a block)."""
    means = []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (s >= a) & (s < b) if b < edges[-1] else (s >= a) & (s <= b)
        if m.any():
            ww = np.ones(m.sum()) if w is None else w[m]
            if ww.sum() > 0:
                means.append(float(np.sum(x[m] * ww) / ww.sum()))
    means = np.array(means)
    if len(means) == 0:
        return math.nan, math.nan, 0
    err = float(np.std(means, ddof=1) / math.sqrt(len(means))) if len(means) > 1 else math.nan
    return float(means.mean()), err, len(means)


def aligned_blocks(s, t, stress, nc, nsl, n, ss, mr, edges) -> dict:
    """Per block (NaN where a block has no data), aligned so that two runs over the same
    window can be differenced block by block: eta, z, slide, frig."""
    nb = len(edges) - 1
    out = {k: np.full(nb, np.nan) for k in ("eta", "z", "slide", "frig")}
    w = np.diff(s, prepend=s[0])
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        i = np.flatnonzero((s >= a) & (s <= b))
        if len(i) > 1 and s[i[-1]] > s[i[0]]:
            out["eta"][k] = stress * (t[i[-1]] - t[i[0]]) / (s[i[-1]] - s[i[0]])
            ww = w[i]
            if ww.sum() > 0:
                out["z"][k] = np.sum(2.0 * nc[i] / n * ww) / ww.sum()
                if np.sum(nc[i] * ww) > 0:
                    out["slide"][k] = np.sum(nsl[i] * ww) / np.sum(nc[i] * ww)
        m = (ss >= a) & (ss < b) if k < nb - 1 else (ss >= a) & (ss <= b)
        if m.any():
            out["frig"][k] = mr[m].mean()
    return out


def paired_err(x: np.ndarray, y: np.ndarray) -> float:
    """Standard error of the mean of the block-by-block differences x - y."""
    if x is None or y is None or len(x) != len(y):
        return math.nan
    d = (x - y)[np.isfinite(x - y)]
    return float(np.std(d, ddof=1) / math.sqrt(len(d))) if len(d) > 1 else math.nan


def eta_blocks(s, t, stress, edges):
    """η/η0 = σ Δt/Δγ over the window, and the standard error of the block values."""
    vals = []
    for a, b in zip(edges[:-1], edges[1:]):
        i = np.flatnonzero((s >= a) & (s <= b))
        if len(i) > 1 and s[i[-1]] > s[i[0]]:
            vals.append(stress * (t[i[-1]] - t[i[0]]) / (s[i[-1]] - s[i[0]]))
    i = np.flatnonzero((s >= edges[0]) & (s <= edges[-1]))
    whole = stress * (t[i[-1]] - t[i[0]]) / (s[i[-1]] - s[i[0]]) if len(i) > 1 else math.nan
    vals = np.array(vals)
    err = float(np.std(vals, ddof=1) / math.sqrt(len(vals))) if len(vals) > 1 else math.nan
    return float(whole), err, vals


def snapshot_data(path: str, cache: dict) -> list[dict]:
    """Per regular snapshot: strain, step, m_rig, mean contact overlap (cached by name)."""
    from hpc_lfdem.box import displacement
    from hpc_lfdem.rigidity.clusters import bonds_from_state, rigid_clusters
    out = []
    with h5py.File(path, "r") as f:
        lx, ly = float(f["box"].attrs["Lx"]), float(f["box"].attrs["Ly"])
        for name in sorted(f["snapshots"]):
            g = f["snapshots"][name]
            if "reason" in g.attrs:
                continue                      # off the snapshot_every grid (end of a round)
            if name not in cache:
                ci, cj = g["contact_i"][...], g["contact_j"][...]
                st = g["contact_state"][...]
                n = g["radius"].shape[0]
                t0 = time.perf_counter()
                res = rigid_clusters(n, ci, cj, None, bonds=bonds_from_state(st))
                t_pebble = time.perf_counter() - t0
                pos, rad = g["position"][...], g["radius"][...]
                ov = math.nan
                if len(ci):
                    d = displacement(pos[ci], pos[cj], lx, ly, float(g.attrs["shear_shift"]))
                    h = rad[ci] + rad[cj] - np.hypot(d[:, 0], d[:, 1])
                    ov = float(np.mean(np.maximum(h, 0.0)))
                cache[name] = dict(strain=float(g.attrs["strain"]), step=int(g.attrs["step"]),
                                   m_rig=res.m_rig, overlap=ov, t_pebble=t_pebble)
            out.append(cache[name])
    return out


def analyse(path: str, meta: dict, args, cache: dict, subsample: int = 1,
            upto: float | None = None) -> dict:
    """Numbers of one run file over strain [--discard, end] (end: its last row, or `upto`
    when that is earlier, to compare with a variant that ran a shorter strain)."""
    with h5py.File(path, "r") as f:
        ts = {k: f["timeseries"][k][...] for k in
              ("strain", "time", "wall", "n_contacts", "n_sliding", "max_overlap")}
        status = str(f.attrs.get("status", "?"))
        n = int(f["scene"].attrs["particles.N"])
        stress = float(f["scene"].attrs["flow.stress"])
    s = np.abs(ts["strain"])
    if upto is not None and len(s) and upto < s[-1]:
        n_keep = int(np.searchsorted(s, upto, side="right"))
        ts = {k: v[:n_keep] for k, v in ts.items()}
        s = s[:n_keep]
    if len(s) < 3:
        return dict(status=status, strain=float(s[-1]) if len(s) else 0.0)
    end = float(s[-1])
    edges = np.linspace(args.discard, end, args.blocks + 1)
    # cost: wall increments within rounds (the first row of a round carries the start-up)
    dw = np.diff(ts["wall"], prepend=0.0)
    ds = np.diff(s, prepend=0.0)
    keep = np.ones(len(s), bool)
    for r in meta.get("round_rows", [0]):
        keep[r:r + 1] = False
    keep &= dw >= 0
    cost = float(dw[keep].sum() / ds[keep].sum())
    steps_per_strain = float(len(s) / end)
    eta, eta_err, _ = eta_blocks(s, ts["time"], stress, edges)
    w = np.diff(s, prepend=s[0])
    z, z_err, _ = block_stats(2.0 * ts["n_contacts"] / n, s, edges, w)
    # sliding share per block: ratio of strain-weighted sums
    shares = []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (s >= a) & (s <= b)
        nc = np.sum(ts["n_contacts"][m] * w[m])
        if nc > 0:
            shares.append(np.sum(ts["n_sliding"][m] * w[m]) / nc)
    shares = np.array(shares)
    m = s >= args.discard
    slide = float(np.sum(ts["n_sliding"][m] * w[m]) / max(np.sum(ts["n_contacts"][m] * w[m]), 1))
    slide_err = float(np.std(shares, ddof=1) / math.sqrt(len(shares))) if len(shares) > 1 \
        else math.nan
    snaps = snapshot_data(path, cache)
    snaps = [x for x in snaps[::subsample] if x["strain"] <= end + 1e-9]
    ss = np.array([x["strain"] for x in snaps])
    mr = np.array([x["m_rig"] for x in snaps])
    frig, frig_err, nb_snap = block_stats(mr, ss, edges)
    ovs = np.array([x["overlap"] for x in snaps if x["strain"] >= args.discard])
    # output cost: a snapshot is written before the step of its row (row index = its step)
    steps = [x["step"] for x in snaps if 0 < x["step"] < len(s)]
    med = float(np.median(dw[keep])) if keep.any() else math.nan
    snap_cost = float(np.median(dw[steps]) - med) if steps else math.nan
    pebble = float(np.median([x["t_pebble"] for x in snaps])) if snaps else math.nan
    blocks = aligned_blocks(s, ts["time"], stress, ts["n_contacts"], ts["n_sliding"], n,
                            ss, mr, edges)
    check = []
    for nb in sorted({args.blocks, max(2, args.blocks // 3)}, reverse=True):
        check.append((nb, eta_blocks(s, ts["time"], stress,
                                     np.linspace(args.discard, end, nb + 1))[1]))
    return dict(status=status, strain=end, cost=cost, blocks_check=check, blocks=blocks,
                steps_per_strain=steps_per_strain,
                eta=eta, eta_err=eta_err, z=z, z_err=z_err, slide=slide, slide_err=slide_err,
                frig=frig, frig_err=frig_err, n_snap=int(np.sum(ss >= args.discard)),
                nb_snap=nb_snap,
                ov_max=float(ts["max_overlap"][s >= args.discard].max()),
                ov_mean=float(np.nanmean(ovs)) if len(ovs) else math.nan,
                snap_cost=snap_cost, pebble=pebble)


def diff(v, e, rv, re, rel=True):
    d = v - rv
    err = math.hypot(e, re)
    if rel:
        d, err = 100 * d / rv, 100 * err / abs(rv)
    return d, err, abs(d) < err


def fmt_diff(d, err, within, unit):
    if not math.isfinite(d):
        return "n/a"
    return f"{d:+.3g}±{err:.2g}{unit}" + (" (within)" if within else "")


QUANT = [("eta", "eta/eta0", True, "%"), ("z", "z", True, "%"),
         ("slide", "sliding", False, ""), ("frig", "f_rig", False, "")]


def table(results: dict, args, loads: list) -> tuple[str, dict]:
    ref = results.get("ref")
    lines = [f"# tradeoff, state {args.state}: N={args.N} phi={args.phi} sigma={args.stress} "
             f"mu={args.mu}; every variant from {args.state_file} (transient "
             f"{args.transient_strain} at default settings)",
             f"# variant strain {args.strain} in rounds of {args.chunk}; window from strain "
             f"{args.discard} cut into {args.blocks} blocks; error bars: standard error of the "
             "block means; diff = variant - ref (eta, z relative in %; sliding share, f_rig "
             "absolute), ± the standard error of the block-by-block differences (paired: "
             "variants start from one state, so their blocks are correlated with ref's), "
             "(within) when |diff| < bar; a variant that ran a shorter strain is compared "
             "with ref over the same window",
             f"# snapshots every {args.snapshot_every} in every run; cost = wall s per strain "
             "inside the run loop (one rank, nice, OMP/OPENBLAS 1 thread, shared 2-core "
             "machine)",
             "# load average (1 min) at round starts: " +
             " ".join(f"{x:.2f}" for x in loads),
             f"# code: {args.code}"]
    hdr = (f"{'variant':16s} {'knob':13s} {'strain':>6s} {'s/strain':>8s} {'steps/str':>9s} "
           f"{'eta/eta0':>14s} {'d_eta':>20s} {'z':>12s} {'d_z':>18s} {'sliding':>13s} "
           f"{'d_sliding':>20s} {'f_rig':>13s} {'d_f_rig':>20s} {'ov_max':>7s} {'ov_mean':>8s}"
           f"  status")
    lines.append(hdr)
    rows = {}
    names = [v for v in args.variants if v in results] + \
        [p for p in PRESET_OF if PRESET_OF[p] in results] + \
        [k for k in results if k.startswith("snap=")]
    for name in names:
        r = results[PRESET_OF.get(name, name)]
        knob = "preset" if name in PRESET_OF else \
            ("snapshot_every" if name.startswith("snap=") else VARIANTS[name][0])
        if "eta" not in r:
            lines.append(f"{name:16s} {knob:13s} {r.get('strain', 0):6.3f} {'':>8s} "
                         f"  {r['status']}: {r.get('message', '')}")
            continue
        cells = []
        row = dict(r)
        rr = ref
        if ref is not None and "eta" in ref and r["strain"] < ref["strain"] - 1e-6:
            rr = ref.get("short", {}).get(round(r["strain"], 6), ref)
        for key, _, rel, unit in QUANT:
            v, e = r[key], r[key + "_err"]
            if rr is not None and "eta" in rr and name != "ref":
                d, err, within = diff(v, e, rr[key], rr[key + "_err"], rel)
                pe = paired_err(r["blocks"][key], rr["blocks"][key])
                if math.isfinite(pe):          # the paired bar replaces the combined one
                    err = 100 * pe / abs(rr[key]) if rel else pe
                    within = abs(d) < err
            else:
                d, err, within = math.nan, math.nan, False
            row[f"d_{key}"], row[f"d_{key}_err"], row[f"d_{key}_within"] = d, err, within
            cells.append((f"{v:.4g}±{e:.2g}", fmt_diff(d, err, within, unit)))
        rows[name] = row
        status = r["status"] + (f": {r['message']}" if r.get("message") else "")
        if name.startswith("snap="):
            status = (f"subsample of ref; +{r['out_cost']:.3g} s/strain output "
                      f"({r['n_snap']} snapshots in the window)")
        lines.append(f"{name:16s} {knob:13s} {r['strain']:6.3f} {r['cost']:8.1f} "
                     f"{r['steps_per_strain']:9.0f} {cells[0][0]:>14s} {cells[0][1]:>20s} "
                     f"{cells[1][0]:>12s} {cells[1][1]:>18s} {cells[2][0]:>13s} "
                     f"{cells[2][1]:>20s} {cells[3][0]:>13s} {cells[3][1]:>20s} "
                     f"{r['ov_max']:7.4f} {r['ov_mean']:8.5f}  {status}")
    if ref is not None and "blocks_check" in ref:
        lines.append("# block-size check (ref): standard error of eta/eta0 with "
                     + ", ".join(f"{nb} blocks {e:.3g}" for nb, e in ref["blocks_check"])
                     + " (a bar growing with the block length means the blocks are correlated "
                     "and the bars above are too small)")
    if ref is not None and "snap_cost" in ref:
        lines.append(f"# output cost per snapshot (ref run): write + extra solve "
                     f"{1e3 * ref['snap_cost']:.2f} ms (median excess of a snapshot row), pebble "
                     f"game {1e3 * ref['pebble']:.2f} ms")
    return "\n".join(lines) + "\n", rows


def plot(rows: dict, path: str, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    for ax, key, lab in ((axes[0], "eta", "|error of η/η0| vs ref (%)"),
                         (axes[1], "frig", "|error of f_rig| vs ref (absolute)")):
        for name, r in rows.items():
            if name.startswith("preset:") or name.startswith("snap="):
                continue
            d = r.get(f"d_{key}")
            x = abs(d) if d is not None and math.isfinite(d) else 0.0
            e = r.get(f"d_{key}_err", 0.0)
            e = e if math.isfinite(e) else 0.0
            mk = "o" if not r.get(f"d_{key}_within") else "s"
            ax.errorbar(x, r["cost"], xerr=e, fmt=mk, ms=5, capsize=2,
                        mfc="none" if r.get(f"d_{key}_within") else None)
            label = name + "".join(f" = {p}" for p, v in PRESET_OF.items() if v == name)
            ax.annotate(label, (x, r["cost"]), fontsize=7, xytext=(3, 3),
                        textcoords="offset points")
        ax.set_yscale("log")
        ax.set_xlabel(lab + "; open squares: within error")
        ax.set_ylabel("wall s per strain (1 rank)")
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---------------------------------------------------------------- main

def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--state", default="a", help="a, b, or a name for the given --phi/--stress")
    p.add_argument("--N", type=int, default=500)
    p.add_argument("--phi", type=float)
    p.add_argument("--stress", type=float)
    p.add_argument("--mu", type=float, default=1.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--transient-strain", type=float)
    p.add_argument("--strain", type=float, help="strain of every variant")
    p.add_argument("--chunk", type=float, default=0.25, help="strain per round")
    p.add_argument("--discard", type=float, default=0.05,
                   help="strain left out at the start of each variant")
    p.add_argument("--blocks", type=int, default=9)
    p.add_argument("--snapshot-every", type=float, default=0.01)
    p.add_argument("--variants", nargs="+", default=DEFAULT_ORDER)
    p.add_argument("--no-advance", nargs="*", default=[],
                   help="variants (of --variants) reported as their run files stand but not "
                        "run further (e.g. one too slow for the time available)")
    p.add_argument("--no-snap-rows", action="store_true")
    p.add_argument("--deadline", type=float, default=0.0,
                   help="seconds after which no new variant round is started (0: none)")
    p.add_argument("--workdir", default=None, help="runs go here (default runs/tradeoff_STATE)")
    p.add_argument("--out", default=None, help="table (default bench_results/tradeoff_STATE.txt)")
    p.add_argument("--png", default=None)
    args = p.parse_args(argv)
    st = STATES.get(args.state, {})
    for k in ("phi", "stress", "transient", "strain"):
        attr = "transient_strain" if k == "transient" else k
        if getattr(args, attr) is None:
            if k not in st:
                p.error(f"--{attr.replace('_', '-')} is needed for state {args.state!r}")
            setattr(args, attr, st[k])
    for v in args.variants:
        if v not in VARIANTS or v in PRESET_OF:
            p.error(f"unknown variant {v!r}; known: {', '.join(DEFAULT_ORDER)}")
    if "ref" not in args.variants:
        args.variants = ["ref"] + args.variants
    work = args.workdir or os.path.join("runs", f"tradeoff_{args.state}")
    out = args.out or os.path.join("bench_results", f"tradeoff_{args.state}.txt")
    png = args.png or os.path.splitext(out)[0] + ".png"
    os.makedirs(work, exist_ok=True)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    log = os.path.join(work, "runs.log")
    import hpc_lfdem
    here = os.path.dirname(os.path.abspath(hpc_lfdem.__file__))
    commit = subprocess.run(["git", "-C", here, "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", here, "status", "--porcelain", "--", "."],
                           capture_output=True, text=True).stdout.strip()
    args.code = (f"hpc_lfdem from {here} (git {commit or 'n/a'}"
                 f"{', uncommitted changes' if dirty else ''}; the code must not change "
                 "while the runs go on)")
    t_start = time.time()
    args.state_file = make_state(args, work, log)
    metafile = os.path.join(work, "meta.json")
    meta = json.load(open(metafile)) if os.path.exists(metafile) else {}
    loads = meta.setdefault("_loads", [])
    caches: dict = {}
    results: dict = {}

    def report():
        for name in args.variants:
            path = os.path.join(work, f"{name}.h5")
            if not os.path.exists(path):
                continue
            m = meta.get(name, {})
            try:
                r = analyse(path, m, args, caches.setdefault(name, {}))
            except (OSError, KeyError, ValueError) as exc:
                r = dict(status="unreadable", message=str(exc), strain=0.0)
            if m.get("message") and r.get("status") not in ("finished", "running"):
                r["message"] = m["message"]
            elif m.get("code", 0) not in (0,):
                r["message"] = f"exit {m['code']}: {m.get('message', '')}"
            results[name] = r
        ref = results.get("ref")
        if ref is not None and "eta" in ref:       # ref over a shorter variant's window
            ref["short"] = {}
            for r in list(results.values()):
                if "eta" in r and r["strain"] < ref["strain"] - 1e-6:
                    ref["short"][round(r["strain"], 6)] = analyse(
                        os.path.join(work, "ref.h5"), meta.get("ref", {}), args,
                        caches["ref"], upto=r["strain"])
        if ref is not None and "eta" in ref and not args.no_snap_rows:
            for iv in (args.snapshot_every,) + SNAP_INTERVALS:
                k = max(1, int(round(iv / args.snapshot_every)))
                r = analyse(os.path.join(work, "ref.h5"), meta.get("ref", {}), args,
                            caches["ref"], subsample=k)
                # the run's cost holds its own snapshot writes; the pebble game comes on top
                per = ref["snap_cost"] + ref["pebble"]
                r["out_cost"] = per / iv
                r["cost"] = ref["cost"] - ref["snap_cost"] / args.snapshot_every + per / iv
                results[f"snap={iv:g}"] = r
        text, rows = table(results, args, loads)
        with open(out, "w") as fh:
            fh.write(text)
        try:
            plot(rows, png, f"state {args.state}: N={args.N} φ={args.phi} σ={args.stress}; "
                 f"variant strain {args.strain}")
        except Exception as exc:             # noqa: BLE001 - the table matters more
            print(f"plot failed: {exc}", file=sys.stderr)
        print(text, flush=True)

    n_rounds = max(1, int(math.ceil(args.strain / args.chunk - 1e-9)))
    for rnd in range(n_rounds):
        target = min(args.strain, (rnd + 1) * args.chunk)
        if args.deadline and time.time() - t_start > args.deadline:
            print(f"deadline: round {rnd + 1} not started", flush=True)
            break
        load_noted = False
        for name in args.variants:
            path = os.path.join(work, f"{name}.h5")
            m = meta.setdefault(name, {"round_rows": []})
            if m.get("target", 0) >= target - 1e-12 or m.get("dead") or name in args.no_advance:
                continue
            sets = base_sets(args) + VARIANTS[name][1] + [
                f"particles.init_file={os.path.abspath(args.state_file)}",
                f"run.snapshot_every={args.snapshot_every}", f"run.strain={target}"]
            if os.path.exists(path) and m.get("target"):
                with h5py.File(path, "r") as f:
                    m["round_rows"].append(int(f["timeseries"]["strain"].shape[0]))
                cmd = ["--resume", path, *sets_args([f"run.strain={target}"])]
            else:
                m["round_rows"] = [0]
                cmd = [*sets_args(sets), "-o", path, "--overwrite"]
            if not load_noted:
                loads.append(round(os.getloadavg()[0], 2))
                load_noted = True
            t0 = time.time()
            code, msg = hpc(cmd, log)
            m.update(code=code, message=msg if code else "", target=target,
                     seconds=m.get("seconds", 0) + time.time() - t0)
            if code not in (0,):
                m["dead"] = True
            print(f"round {rnd + 1} {name}: to strain {target} exit {code} "
                  f"{time.time() - t0:.0f} s load {os.getloadavg()[0]:.2f} {msg}", flush=True)
            with open(metafile, "w") as fh:
                json.dump(meta, fh)
        report()
    if not results:
        report()
    return 0


if __name__ == "__main__":
    sys.exit(main())
