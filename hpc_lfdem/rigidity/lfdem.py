"""Reader for LF-DEM's interaction output int_*.dat (ryseto/LF_DEM).

Layout (as written by LF-DEM): header lines starting with '#' (among them '# np N'), then per
snapshot a line '# strain n_interactions [time]' followed by one row per interaction whose first
three columns are particle 1, particle 2 and the contact state (0 no contact, 1 frictionless,
2 non-sliding frictional, 3 sliding frictional); later columns (normal vector, gap, forces)
are not needed here.
"""
from __future__ import annotations

import numpy as np

from hpc_lfdem.rigidity.clusters import bonds_from_state


def _numbers(tokens: list[str]) -> list[float] | None:
    try:
        return [float(t) for t in tokens]
    except ValueError:
        return None


def read_int_file(path: str, n_particles: int | None = None) -> tuple[int, list[dict]]:
    """Returns (N, snapshots) with each snapshot a dict of strain, i, j (M,), bonds (M,).

    N is n_particles when given, else the '# np N' header, else 1 + the largest id seen.
    Rows with state 0 (no contact) are dropped.
    """
    header_np = None
    snaps: list[dict] = []
    rows: list[list[int]] = []

    def close():
        if snaps:
            arr = np.array(rows, np.int64).reshape(-1, 3)
            arr = arr[arr[:, 2] > 0]
            snaps[-1].update(i=arr[:, 0], j=arr[:, 1], bonds=bonds_from_state(arr[:, 2]))

    with open(path) as fh:
        for line in fh:
            s = line.strip()
            if not s:
                continue
            if s.startswith("#"):
                tokens = s[1:].split()
                nums = _numbers(tokens)
                if nums is not None and len(nums) >= 2:
                    close()
                    rows = []
                    snaps.append(dict(strain=nums[0]))
                elif len(tokens) >= 2 and tokens[0] == "np":
                    header_np = int(float(tokens[1]))
                continue
            if not snaps:
                raise ValueError(f"{path}: data row before any snapshot header")
            t = s.split()
            rows.append([int(t[0]), int(t[1]), int(float(t[2]))])
    close()
    n = n_particles or header_np
    if n is None:
        top = [int(max(x["i"].max(), x["j"].max())) for x in snaps if x["i"].size]
        n = max(top) + 1 if top else 0
    return int(n), snaps
