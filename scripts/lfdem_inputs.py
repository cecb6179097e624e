"""Inputs for one state point in both codes, from one packing: LF-DEM's conf.dat and params.txt,
our conf.npz and scene.toml, and the two commands (commands.sh), for docs/validation.md.

    python scripts/lfdem_inputs.py DIR --N 500 --phi 0.76 --seed 502 --stress 100 --mu 1 \
        [--strain 6] [--lfdem PATH_TO_LF_DEM]

The packing is ours (hpc_lfdem.packing.random_packing: radii 1 and 1.4, equal area fractions,
square box, overlaps relaxed below 1e-4 a), small particles first as LF-DEM expects. Our scene
gets φ and the small area share from the radii and LF-DEM's box, so both codes have the same
box to round-off, and the LF-DEM model's keys (docs/physics.md): tangential lubrication,
δ = 1e-3, cutoff 0.5, kn = 1e4, kt = kn/2, normal dashpot τ = 1e-3, Coulomb μ_s = μ_d = μ,
repulsion F0 = 1, λ = 0.05, Euler, explicit scheme, disp_max = 2e-3, σ in repulsion units
(LF-DEM `-s SIGMAr`). Snapshots (ours) and configurations (LF-DEM) every 0.05 strain, LF-DEM's
data every 0.002.
"""
from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

from hpc_lfdem import scene as scene_mod
from hpc_lfdem.io import lfdem
from hpc_lfdem.packing import random_packing

SCENE = """[particles]
N = {N}
phi = {phi!r}
radius_ratio = 1.4
small_area_fraction = {share!r}
init_file = "conf.npz"
[box]
aspect = 1.0
[flow]
mode = "stress"
stress = {stress!r}
[run]
strain = {strain!r}
disp_max = 2e-3
integrator = "euler"
scheme = "explicit"
snapshot_every = 0.05
"""   # then LF-DEM's model: lfdem.model_tables(mu)

PARAMS = """/* LF-DEM 00fa7cc parameters matching scene.toml (scripts/lfdem_inputs.py) */
lubrication_model = tangential;
friction_model = 1;
mu_static = {mu!r};
mu_dynamic = {mu!r};
mu_rolling = 0;
kn = 1e4r;
kt = 0.5kn;
kr = 0kn;
contact_relaxation_time = 1e-3r;
lub_max_gap = 0.5;
lub_reduce_parameter = 1e-3;
repulsive_length = 0.05;
integration_method = 0;
disp_max = 2e-3;
origin_zero_flow = false;
out_data_particle = true;
out_data_interaction = true;
time_end = {strain!r}h;
time_interval_output_data = 0.002h;
time_interval_output_config = 0.05h;
"""

COMMANDS = """#!/usr/bin/env bash
# both codes, one thread each, from this folder
set -euo pipefail
cd "$(dirname "$0")"
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 OMP_THREAD_LIMIT=1 NUMBA_NUM_THREADS=1
mkdir -p lfdem
(cd lfdem && {lfdem} -f -s {stress!r}r ../conf.dat ../params.txt > stdout.txt 2>&1)
hpc-lfdem run scene.toml -o run.h5 > ours_stdout.txt 2>&1
python {compare} run.h5 lfdem --out table.txt
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dir")
    ap.add_argument("--N", type=int, default=500)
    ap.add_argument("--phi", type=float, default=0.76)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--stress", type=float, default=100.0)
    ap.add_argument("--mu", type=float, default=1.0)
    ap.add_argument("--strain", type=float, default=6.0)
    ap.add_argument("--lfdem", default="LF_DEM", help="LF-DEM executable (LF_DEM)")
    a = ap.parse_args(argv)
    if not 0.3 <= a.phi <= 0.9:
        ap.error(f"--phi = {a.phi}: allowed 0.3-0.9")
    base = scene_mod.load(SCENE.format(N=a.N, phi=a.phi, share=0.5, stress=a.stress,
                                       strain=a.strain).replace('init_file = "conf.npz"\n', "")
                          + lfdem.model_tables(a.mu))
    p = base.particles
    lx, ly = base.box_lengths()
    pos, rad = random_packing(a.N, p.radius_ratio, p.small_area_fraction, lx, ly, a.seed,
                              tol=1e-4)
    order = np.argsort(rad, kind="stable")            # LF-DEM: small particles first
    pos, rad = pos[order], rad[order]
    area = math.pi * float(np.sum(rad**2))
    phi = area / (lx * ly)
    share = math.pi * float(np.sum(rad[rad == 1.0] ** 2)) / area
    ns = int(np.sum(rad == 1.0))
    os.makedirs(a.dir, exist_ok=True)
    with open(os.path.join(a.dir, "conf.dat"), "w") as f:
        f.write("# np1 np2 vf lx ly lz vf1 vf2 dispx\n")
        f.write(f"# {ns} {a.N - ns} {phi!r} {lx!r} 0 {ly!r} {phi * share!r} "
                f"{phi * (1 - share)!r} 0\n")
        for (x, y), r in zip(pos, rad):
            f.write(f"{x!r} 0 {y!r} {r!r}\n")
    np.savez(os.path.join(a.dir, "conf.npz"), position=pos, radius=rad)
    text = (SCENE.format(N=a.N, phi=phi, share=share, stress=a.stress, strain=a.strain)
            + lfdem.model_tables(a.mu))
    sc = scene_mod.load(text)
    lx2, ly2 = sc.box_lengths()
    assert abs(lx2 / lx - 1) < 1e-14 and abs(ly2 / ly - 1) < 1e-14, (lx, lx2, ly, ly2)
    with open(os.path.join(a.dir, "scene.toml"), "w") as f:
        f.write(text)
    with open(os.path.join(a.dir, "params.txt"), "w") as f:
        f.write(PARAMS.format(mu=a.mu, strain=a.strain))
    compare = os.path.join(os.path.dirname(os.path.abspath(__file__)), "compare_lfdem.py")
    with open(os.path.join(a.dir, "commands.sh"), "w") as f:
        f.write(COMMANDS.format(lfdem=a.lfdem, stress=a.stress, compare=compare))
    print(f"{a.dir}: N = {a.N}, φ = {phi:.6f}, L = {lx:.6f}, seed {a.seed}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
