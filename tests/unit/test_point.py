"""analysis.point on a synthetic run file whose averages are known exactly."""
import h5py
import numpy as np
import pytest

from hpc_lfdem.analysis import point

SCENE = """[particles]
N = 100
phi = 0.8
[flow]
mode = "stress"
stress = 10.0
[contact]
mu = 0.5
"""


def write(path, rng, rows=4000, snaps=200, transient=1.0, strain_end=5.0):
    """Time series: γ̇ alternating 1 and 3 with equal dt (so ⟨γ̇⟩_t = 2, strain per row
    alternating), σ_xy = 10 of which contact 6, repulsive 1, hydro 3: η = 10/2 = 5 exactly,
    parts 3, 0.5, 1.5. Rigidity: m_rig random, sizes random, strains uniform in [0, 5]."""
    rate = np.where(np.arange(rows) % 2, 3.0, 1.0)
    dt = np.full(rows, strain_end / (2.0 * rows))
    strain = np.cumsum(rate * dt)
    with h5py.File(path, "w") as f:
        f.create_group("scene").attrs["text"] = SCENE
        f.create_group("box").attrs.update({"Lx": 10.0, "Ly": 10.0})
        ts = f.create_group("timeseries")
        cols = dict(strain=strain, dt=dt, shear_rate=rate, stress_total=np.full(rows, 10.0),
                    stress_contact=np.full(rows, 6.0), stress_repulsive=np.full(rows, 1.0),
                    stress_hydro=np.full(rows, 3.0))
        for k, v in cols.items():
            ts[k] = v
        f.create_group("snapshots")
        r = f.create_group("rigidity")
        sstrain = np.linspace(0, strain_end, snaps)
        m = rng.uniform(0, 0.6, snaps)
        sizes = [rng.integers(3, 90, rng.integers(0, 5)) for _ in range(snaps)]
        for k in range(snaps):
            g = r.create_group(f"{k:06d}")
            g["sizes"] = sizes[k].astype(np.int64)
            g["label"] = np.full(100, -1)
            g["bulk"] = np.zeros(100, bool)
        s = r.create_group("summary")
        s["snapshot"] = np.arange(snaps)
        s["snapshot_strain"] = sstrain
        s["m_rig"] = m
        s["largest"] = np.array([x.max() if x.size else 0 for x in sizes])
        s["spans"] = np.array([int(x.size > 2) for x in sizes])
    keep = sstrain > transient
    return m[keep], [sizes[k] for k in np.flatnonzero(keep)]


def test_point_averages_exact(tmp_path):
    rng = np.random.default_rng(1)
    path = str(tmp_path / "p.h5")
    m, sizes = write(path, rng)
    res = point.analyse_point([path], transient=1.0, bin_strain=0.1)
    assert (res.N, res.phi, res.stress, res.mu) == (100, 0.8, 10.0, 0.5)
    # rheology: η = Σσ dt / Σγ̇ dt over the steady rows is 5 to rounding (a row-weighted mean
    # of σ/γ̇ would give (10 + 10/3)/2 = 6.7). A 0.1-strain bin holds ~80 rows; an odd count
    # shifts its ratio by ≤ 2/80, so over ~40 bins the error of the mean is ≲ 0.025/√40 < 0.5%
    assert res.eta == pytest.approx(5.0, rel=1e-9) and 0 <= res.eta_err < 5e-3 * 5.0
    assert res.eta_contact == pytest.approx(3.0) and res.eta_repulsive == pytest.approx(0.5)
    assert res.eta_hydro == pytest.approx(1.5) and res.shear_rate == pytest.approx(2.0)
    assert res.strain_sampled == pytest.approx(4.0, abs=2e-3)   # 5 − 1, to one row
    assert res.snapshots == m.size
    assert res.f_rig == pytest.approx(m.mean())
    assert res.chi_rig == pytest.approx(100 * m.var(ddof=1))
    # iid uniform m: error of the mean ≈ sd/√n (τ ≈ 1 within its 50% noise at n = 160)
    assert res.f_rig_err == pytest.approx(m.std(ddof=1) / np.sqrt(m.size), rel=0.5)
    allsz = np.concatenate(sizes).astype(float)
    assert res.mean_n == pytest.approx((allsz**2).sum() / allsz.sum())
    assert res.mean_n_err > 0
    assert res.spanning == pytest.approx(np.mean([s.size > 2 for s in sizes]))
    # P(n): normalised over the integers, Σ P_b w_b = 1; every size counted once
    edges = point.log_bins(100)
    assert res.pn_p.size == edges.size - 1
    assert np.sum(res.pn_p * np.diff(edges)) == pytest.approx(1.0)
    assert res.all_sizes.size == allsz.size


def test_two_seeds_combined(tmp_path):
    rng = np.random.default_rng(2)
    p1, p2 = str(tmp_path / "a.h5"), str(tmp_path / "b.h5")
    m1, _ = write(p1, rng)
    m2, _ = write(p2, rng)
    res = point.analyse_point([p1, p2], transient=1.0)
    assert res.seeds == 2 and res.snapshots == m1.size + m2.size
    # equal sample counts: equal weights
    assert res.f_rig == pytest.approx(0.5 * (m1.mean() + m2.mean()))
    assert res.chi_rig == pytest.approx(50 * (m1.var(ddof=1) + m2.var(ddof=1)))


def test_log_bins_cover_every_integer_once():
    for n in (3, 10, 100, 2000):
        e = point.log_bins(n)
        assert e[0] == 1 and e[-1] == n + 1 and np.all(np.diff(e) >= 1)


def test_f_chi_corr_of_skewed_snapshots():
    """i.i.d. exponential m (skewed): the sample mean and variance correlate at
    μ₃/√(σ²(μ₄ − σ⁴)) = 2/√8 ≈ 0.707; two seeds of 20 000 snapshots combined keep it
    (one estimate from ~20 000 blocks of one sample has sd ~0.01 for the normal part,
    more from the heavy tail: tolerance 0.1). A symmetric m (uniform) gives ~0."""
    from hpc_lfdem.analysis import statistics as st
    rng = np.random.default_rng(3)
    for draw, want in ((rng.exponential, 2 / np.sqrt(8)), (rng.uniform, 0.0)):
        seeds = [dict(m=draw(size=20_000)) for _ in range(2)]
        fm = [st.mean_error(s["m"]) for s in seeds]
        vm = [st.variance_error(s["m"]) for s in seeds]
        assert point._combined_corr(seeds, fm, vm) == pytest.approx(want, abs=0.1)
