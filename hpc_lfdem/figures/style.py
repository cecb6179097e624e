"""Journal-column figure sizes and saving as PNG + PDF."""
from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

COLUMN = 3.4          # in, one column (APS/PRL)
DOUBLE = 7.0          # in, two columns
RC = {"font.size": 8, "axes.labelsize": 8, "legend.fontsize": 6.5, "xtick.labelsize": 7,
      "ytick.labelsize": 7, "lines.markersize": 3.5, "lines.linewidth": 1.0,
      "axes.linewidth": 0.6, "savefig.dpi": 200, "figure.dpi": 100}

STRESS = r"$\sigma\ /\ \eta_0\dot\gamma_0$"
ETA = r"$\eta_r = \eta / \eta_0$"


def figure(width: float = COLUMN, aspect: float = 0.75, ncols: int = 1, nrows: int = 1):
    plt.rcParams.update(RC)
    fig, ax = plt.subplots(nrows, ncols, figsize=(width, width * aspect), squeeze=False,
                           constrained_layout=True)
    return fig, ax


def save(fig, outdir: str, name: str) -> list[str]:
    os.makedirs(outdir, exist_ok=True)
    paths = [os.path.join(outdir, f"{name}.{ext}") for ext in ("png", "pdf")]
    for p in paths:
        fig.savefig(p)
    plt.close(fig)
    return paths
