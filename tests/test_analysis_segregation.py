"""Hand-made beds with known layer compositions, VSR and settling (thesis ch. 2, ch. 4)."""
import numpy as np
import pytest

from taichi_dem.analysis import segregation as seg


def _stratified_bed(rng, counts_small, n_per_layer=20, d=0.01):
    """Four layers, each n_per_layer equal-mass particles; counts_small[k] are species 0."""
    z, sp = [], []
    for k, ns in enumerate(counts_small):
        zk = k * 0.05 + rng.uniform(0.0, 0.04, n_per_layer)   # layers well separated in z
        lab = np.array([0] * ns + [1] * (n_per_layer - ns))
        rng.shuffle(lab)
        z.append(zk)
        sp.append(lab)
    return np.concatenate(z), np.concatenate(sp)


def test_layer_fractions_of_stratified_bed():
    rng = np.random.default_rng(1)
    counts = [14, 12, 10, 4]                        # small particles per layer, bottom to top
    z, sp = _stratified_bed(rng, counts)
    perm = rng.permutation(z.size)                  # input order must not matter
    f = seg.layer_mass_fractions(z[perm], 2.0e-4, sp[perm], n_layers=4)
    expected = np.array(counts) / 20.0
    np.testing.assert_allclose(f[:, 0], expected, atol=1e-12)
    np.testing.assert_allclose(f.sum(axis=1), 1.0, atol=1e-12)


def test_layer_cut_splits_a_straddling_particle_by_mass():
    # masses 1 (species a, lowest) and 3 (species b): total 4, the cut at 2 kg falls inside b,
    # so the bottom layer is 1 kg of a + 1 kg of b.
    f, lab = seg.layer_mass_fractions([0.0, 1.0], [1.0, 3.0], ["a", "b"], n_layers=2,
                                      return_species=True)
    assert list(lab) == ["a", "b"]
    np.testing.assert_allclose(f, [[0.5, 0.5], [0.0, 1.0]], atol=1e-12)


def test_unequal_layer_weights():
    # 10 unit masses, species 0 are the lowest 3; layers of 30 % and 70 % of the mass
    z = np.arange(10.0)
    sp = np.array([0] * 3 + [1] * 7)
    f = seg.layer_mass_fractions(z, 1.0, sp, n_layers=2, layer_weights=[3, 7])
    np.testing.assert_allclose(f[:, 0], [1.0, 0.0], atol=1e-12)


def test_relative_error_eq26():
    sim = [0.6, 0.5, 0.45, 0.4]
    exp = [0.5, 0.5, 0.5, 0.5]
    # (0.1/0.5 + 0 + 0.05/0.5 + 0.1/0.5) / 4 = (0.2 + 0 + 0.1 + 0.2) / 4
    assert seg.relative_error_eq26(sim, exp) == pytest.approx(0.125, abs=1e-12)
    assert seg.relative_error_eq26(exp, exp) == 0.0
    with pytest.raises(ValueError):
        seg.relative_error_eq26(sim, [0.5, 0.0, 0.5, 0.5])


def test_bed_height_of_a_lattice_and_settling():
    r = 0.005
    x = np.arange(10) * 2 * r
    def lattice(n_rows, gap):            # simple cubic stacking, rows spaced 2r + gap
        zz = r + np.arange(n_rows)[:, None] * (2 * r + gap) + 0 * x[None, :]
        return zz.ravel()
    z0 = lattice(5, 0.002)               # loose: top of bed at r + 4*(0.012) + r
    z1 = lattice(5, 0.0)                 # settled: 10 r
    h0 = seg.bed_height(z0, radius=r, top_fraction=0.2)   # the 10 top particles = top row
    assert h0 == pytest.approx(2 * r + 4 * 0.012, abs=1e-12)
    curve = seg.settling_curve([0.0, 60.0], np.stack([z0, z1]), radius=r, top_fraction=0.2)
    np.testing.assert_allclose(curve["height"], [0.058, 0.05], atol=1e-12)
    np.testing.assert_allclose(curve["percent_of_initial"], [100.0, 100 * 0.05 / 0.058], rtol=1e-12)
    # floor moving with the container: heights are measured from it
    hb = seg.bed_height(np.stack([z1 + 0.003, z1 - 0.001]), radius=r, top_fraction=0.2,
                        floor_z=np.array([0.003, -0.001]))
    np.testing.assert_allclose(hb, [0.05, 0.05], atol=1e-12)
    # packing fraction of the settled simple cubic lattice is pi/6
    vol = 50 * 4 / 3 * np.pi * r ** 3
    area = (10 * 2 * r) * (2 * r)
    assert seg.packing_fraction(vol, area, 0.05) == pytest.approx(np.pi / 6, rel=1e-12)


def test_surface_height_ignores_one_bouncing_particle():
    r = 0.005
    xs = np.linspace(0.005, 0.095, 10)
    pos = np.array([[x, 0.005, zz] for x in xs for zz in (0.005, 0.015, 0.025)])
    pos = np.vstack([pos, [[0.05, 0.005, 0.2]]])   # one particle flying high
    h = seg.surface_height_columns(pos, r, (0.0, 0.1, 0.0, 0.01), n_bins=(10, 1))
    assert h == pytest.approx(0.03, abs=1e-12)


def test_vsr_eq41_and_floor_offset():
    z = np.array([0.02, 0.04, 0.01, 0.03, 0.02])
    rod = np.array([True, True, False, False, False])
    # h_rod = 0.03, h_sph = 0.02
    assert seg.vsr(z, rod) == pytest.approx(1.5, rel=1e-12)
    # same bed lifted by the container by 5 mm: unchanged when the floor is given
    assert seg.vsr(z + 0.005, rod, floor_z=0.005) == pytest.approx(1.5, rel=1e-12)
    # mass weighting: rod at 0.04 three times heavier -> (0.02 + 3*0.04)/4 = 0.035
    assert seg.vsr(z, rod, mass=[1, 3, 1, 1, 1]) == pytest.approx(0.035 / 0.02, rel=1e-12)
    series = seg.vsr(np.stack([z, z * 2]), rod)
    np.testing.assert_allclose(series, [1.5, 1.5], rtol=1e-12)


def test_vsr_time_average_eq42():
    t = np.array([500.0, 580.0, 610.0, 650.0, 700.0, 777.0, 820.0, 900.0])
    v = 1.0 + 1e-3 * (t - 600.0)          # linear: mean over [600, 800] is VSR(700) = 1.1
    assert seg.vsr_time_average(t, v) == pytest.approx(1.1, abs=1e-12)
    # a step from 0.8 to 1.2 at t = 650 (sampled densely): mean = (50*0.8 + 150*1.2)/200 = 1.1
    t2 = np.linspace(0, 1000, 100001)
    v2 = np.where(t2 < 650, 0.8, 1.2)
    assert seg.vsr_time_average(t2, v2, 600, 800) == pytest.approx(1.1, abs=1e-4)
    with pytest.raises(ValueError):
        seg.vsr_time_average(t, v, 400.0, 800.0)


def test_top_half_number_fraction():
    z = np.array([0.01, 0.02, 0.03, 0.04, 0.06, 0.07, 0.08, 0.09])
    long_ = np.array([1, 1, 1, 0, 1, 0, 0, 0], bool)
    # bed top given as 0.1 m: split at 0.05 -> top half = last four, one long
    assert seg.top_half_number_fraction(z, long_, bed_top=0.1) == pytest.approx(0.25)
    assert seg.top_half_number_fraction(z, long_, split="count") == pytest.approx(0.25)
    # split by height at 0.05 m with the bed top from the particles (top particle at 0.09 + r)
    assert seg.top_half_number_fraction(z, long_, radius=0.01, top_fraction=0.125) == pytest.approx(0.25)
