"""Numerical stability at the ends of the parameter ranges: every case ends with finite
numbers and overlaps within run.max_overlap, or stops (exit 3, status 'failed') with a message
that names what went wrong and the key to change, or is recorded as jammed. Quick cases run
by default (N = 80, a few hundred steps); the long and large ones are marked slow."""
from __future__ import annotations

import h5py
import numpy as np
import pytest

from hpc_lfdem import cli

QUICK = {
    "phi_0.86": ["particles.phi=0.86"],
    "sigma_0.01": ["flow.stress=0.01"],
    "sigma_1e4": ["flow.stress=1e4", "contact.kn=1e6"],
    "mu_0": ["contact.mu=0.0"],
    "mu_100": ["contact.mu=100.0", "particles.phi=0.80"],
    "delta_1e-6": ["lubrication.delta=1e-6"],
    "kn_1e8": ["contact.kn=1e8"],
    "disp_max_1e-5": ["run.disp_max=1e-5"],
    "dt_max_1e-8": ["run.dt_max=1e-8"],
    "implicit_phi_0.84": ["particles.phi=0.84", 'run.scheme="implicit"', "flow.stress=1.0"],
}
# cases whose outcome is known: (exit code, words in the message)
EXPECTED = {
    "soft_kn_for_sigma": (["contact.kn=1e2", "flow.stress=1e3"], 3, "contact.kn"),
    "rattling_step": (["run.disp_max=0.1", "contact.kn=1e8"], 3, "run."),
}


def run_case(tmp_path, sets, steps=300, n=80):
    out = tmp_path / "x.h5"
    args = ["run", "-o", str(out), "--quiet", "--set", f"particles.N={n}",
            "--set", f"run.max_steps={steps}", "--set", "run.strain=5.0"]
    for s in sets:
        args += ["--set", s]
    return cli.main(args), out


def check_contract(code, out, err):
    assert code in (0, 3), err
    with h5py.File(out) as f:
        status = f.attrs["status"]
        ts = {k: f["timeseries"][k][...] for k in ("stress_total", "shear_rate", "max_overlap")}
        limit = f["scene"].attrs["run.max_overlap"]
    if code == 0:
        assert status in ("finished", "jammed")
        for k, v in ts.items():
            assert np.all(np.isfinite(v)), k
        assert ts["max_overlap"].max() <= limit
    else:
        assert status == "failed"
        assert "stopped:" in err and ("run." in err or "contact." in err)


@pytest.mark.parametrize("case", sorted(QUICK))
def test_extreme_case_ends_cleanly(case, tmp_path, capsys):
    code, out = run_case(tmp_path, QUICK[case])
    check_contract(code, out, capsys.readouterr().err)


@pytest.mark.parametrize("case", sorted(EXPECTED))
def test_known_failures_are_named(case, tmp_path, capsys):
    sets, want, word = EXPECTED[case]
    code, out = run_case(tmp_path, sets, steps=3000)
    err = capsys.readouterr().err
    assert code == want, err
    assert word in err


@pytest.mark.parametrize("land_every", ["0.1", "0.002"])
def test_rattling_with_landings_is_named(tmp_path, capsys, land_every):
    """The rattling_step case with landings: as in LF-DEM a step is cut at an output also
    when γ̇ goes back, so the strain creeps (0.33 in 3,000 steps, 2,750 sign changes, no
    verdict before the guard counted cut steps) while the guard's strain test waits for it
    to move on."""
    sets = EXPECTED["rattling_step"][0] + [f"run.land_every={land_every}"]
    code, out = run_case(tmp_path, sets, steps=3000)
    err = capsys.readouterr().err
    assert code == 3, err
    assert "unstable" in err and "run.disp_max" in err


def test_touching_and_overlapping_start(tmp_path, capsys):
    """A starting configuration with a gap of 1e-8 and an overlap of 2 % of a radius: pairs
    of particles on a coarse grid (φ = 0.15), one pair per node, gaps 0.5 except those two."""
    from hpc_lfdem import scene
    n = 80
    sc = scene.load(None, [f"particles.N={n}", "particles.phi=0.15"])
    lx, ly = sc.box_lengths()
    from hpc_lfdem.scene import species_counts
    ns, nl = species_counts(n, 1.4, 0.5)
    rad = np.array([1.0] * ns + [1.4] * nl)
    rng = np.random.default_rng(5)
    rng.shuffle(rad)
    nodes = n // 2
    nx = int(np.ceil(np.sqrt(nodes * lx / ly)))
    ny = int(np.ceil(nodes / nx))
    assert lx / nx > 2 * (2 * 1.4) + 0.6 and ly / ny > 2 * 1.4 + 0.1
    pos = np.zeros((n, 2))
    gaps = np.full(nodes, 0.5)
    gaps[0], gaps[1] = 1e-8, -0.02
    for k in range(nodes):
        c = np.array([(k % nx + 0.5) * lx / nx, (k // nx + 0.5) * ly / ny])
        a, b = rad[2 * k], rad[2 * k + 1]
        d = a + b + gaps[k]
        pos[2 * k], pos[2 * k + 1] = c - [d / 2, 0], c + [d / 2, 0]
    init = tmp_path / "init.npz"
    np.savez(init, position=pos, radius=rad, box=np.array([lx, ly]))
    code, out = run_case(tmp_path, [f'particles.init_file="{init}"', "particles.phi=0.15"],
                         n=n)
    check_contract(code, out, capsys.readouterr().err)


# Measured once (one run each, load 4-7 on the shared machine): N = 8000, 2000 steps, 621 s;
# strain 20 at N = 500, about 200,000 steps, 2997 s. Both passed the contract below.
@pytest.mark.slow
@pytest.mark.parametrize("case", [["particles.N=8000"], ["run.strain=20.0"]])
def test_large_and_long(case, tmp_path, capsys):
    code, out = run_case(tmp_path, case, steps=2000 if "N=8000" in case[0] else 0,
                         n=8000 if "N=8000" in case[0] else 500)
    check_contract(code, out, capsys.readouterr().err)
