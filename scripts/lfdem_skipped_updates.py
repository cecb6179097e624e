"""How much LF-DEM's skipped interaction updates touch: a measurement on our trajectory.

    python scripts/lfdem_skipped_updates.py SCENE.toml [--start RUN.h5] [--steps 3000] [--out F]

When a pair leaves LF-DEM's interaction range ((2 + lub_max_gap)(a_i + a_j)/2), its update loop
(System::updateInteractions, 00fa7cc) moves the last interaction of its list into the freed
slot and then steps past that slot, so the moved interaction keeps last step's geometry and
forces for one step, and its slip is left out of the next dt. Which interaction that is
depends on the order of LF-DEM's list: new pairs are appended (checkNewInteraction, before the
update loop), a removed one is replaced by the last. This script runs our engine from the
scene (the LF-DEM model) and keeps a list in LF-DEM's order along the way (pairs entering the
range in one step appended in (i, j) order, LF-DEM's box order being unknown), and counts per
step the pairs that leave, the interactions skipped, and what the skipped ones were: their
reduced gap and whether they were contacts. It prints a table (docs/validation.md).
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np
from mpi4py import MPI

from hpc_lfdem import scene as scene_mod
from hpc_lfdem.io.runfile import read_initial, read_shift
from hpc_lfdem.simulation import Simulation

LFDEM_RANGE = 2.5      # (2 + lub_max_gap)(a_i + a_j)/2, lub_max_gap = 0.5


def in_range(sim) -> dict:
    """{(gid i, gid j): reduced gap} of the pairs within LF-DEM's range."""
    d = sim.pos_all[sim.pj] - sim.pos_all[sim.pi]
    s = 0.5 * (sim.radius_all[sim.pi] + sim.radius_all[sim.pj])
    r = np.hypot(d[:, 0], d[:, 1]) / s
    g = sim.gid_all
    out = {}
    for a, b, q in zip(sim.pi[r < LFDEM_RANGE], sim.pj[r < LFDEM_RANGE], r[r < LFDEM_RANGE]):
        i, j = int(g[a]), int(g[b])
        out[(min(i, j), max(i, j))] = float(q) - 2.0
    return out


def lfdem_update(order: list, now: set) -> list:
    """One pass of LF-DEM's update loop over `order` (modified in place) with the pairs `now`
    still in range; returns the pairs it stepped past (moved into a freed slot)."""
    skipped = []
    k = 0
    while k < len(order):
        if order[k] not in now:
            order[k] = order[-1]
            order.pop()
            if k < len(order):
                skipped.append(order[k])
        k += 1
    return skipped


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scene")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--start", help="a run file (its last snapshot) or .npz to start from")
    ap.add_argument("--out")
    a = ap.parse_args(argv)
    here = os.path.dirname(os.path.abspath(a.scene))
    sc = scene_mod.load(open(a.scene).read())
    start = a.start or (os.path.join(here, sc.particles.init_file)
                        if sc.particles.init_file else None)
    initial, shift = None, 0.0
    if start:                    # a .npz packing, or a run file's last snapshot (steady state)
        lx, ly = sc.box_lengths()
        initial = read_initial(start, sc.particles.N, sc.particles.phi, lx, ly)
        shift = read_shift(start)
    sim = Simulation(sc, MPI.COMM_SELF, initial=initial, shift=shift)
    pairs = in_range(sim)
    order = sorted(pairs)
    left = skipped = skipped_contacts = steps_with = fresh = 0
    gaps, contact_steps = [], 0
    strain0 = sim.strain
    for _ in range(a.steps):
        contacts = {k for k, h in pairs.items() if h < 0}
        sim.step()
        new = in_range(sim)
        order += sorted(set(new) - set(pairs))       # checkNewInteraction, then the update
        gone = len(set(pairs) - set(new))
        hit = lfdem_update(order, set(new))
        left += gone
        steps_with += bool(hit)
        skipped += len(hit)
        skipped_contacts += sum(k in contacts for k in hit)
        gaps += [pairs.get(k, new.get(k, np.nan)) for k in hit]
        fresh += sum(k not in pairs for k in hit)
        contact_steps += len(contacts)
        pairs = new
    gaps = np.array(gaps)
    lines = [f"# {a.scene}: {a.steps} steps, strain {strain0:.4f} -> {sim.strain:.4f}, "
             f"{len(pairs)} interactions at the end",
             f"pairs leaving the range per step      {left / a.steps:.4f}",
             f"steps with a skipped update           {steps_with / a.steps:.4f}",
             f"skipped updates                       {skipped}",
             f"  of them contacts                    {skipped_contacts} (of {contact_steps} "
             f"contact-steps: {skipped_contacts / max(contact_steps, 1):.2e})",
             f"  of them created in the same step    {fresh}",
             f"  reduced gap, min / median           "
             + (f"{np.nanmin(gaps):.3f} / {np.nanmedian(gaps):.3f}" if len(gaps) else "-"),
             f"  with reduced gap below 0.1          {int(np.sum(gaps < 0.1))}"]
    text = "\n".join(lines)
    print(text)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
