"""Granular temperature eq 2.2, fluctuant energy eq 3.6, barriers eq 3.3-3.4, phase diagram."""
import math
import sys

import numpy as np
import pytest

from taichi_dem.analysis import energy


def test_bulk_motion_carries_no_fluctuant_energy():
    v = np.tile([0.1, -0.2, 0.7], (50, 1))
    assert energy.granular_temperature(v, 0.01) == pytest.approx(0.0, abs=1e-18)
    assert energy.mean_fluctuant_kinetic_energy(v, 0.01) == pytest.approx(0.0, abs=1e-18)


def test_two_particles_in_a_moving_frame():
    # +-1 m/s along x on top of a 5 m/s vertical bulk motion; m = 2 kg each
    v = np.array([[1.0, 0.0, 5.0], [-1.0, 0.0, 5.0]])
    # eq 2.2: (1/2) * sum (2/2) * 1 = 1 J ; eq 3.6: 2 * (1 + 1) / 2 = 2 J
    assert energy.granular_temperature(v, 2.0) == pytest.approx(1.0)
    assert energy.mean_fluctuant_kinetic_energy(v, 2.0) == pytest.approx(2.0)
    # per-particle masses; v_bar is the plain mean (eq 2.3) = (0, 0, 5)
    assert energy.granular_temperature(v, [1.0, 3.0]) == pytest.approx((0.5 + 1.5) / 2)
    # frames axis and a dead particle that must be ignored
    frames = np.stack([v, 3 * v])
    np.testing.assert_allclose(energy.mean_fluctuant_kinetic_energy(frames, 2.0), [2.0, 18.0])
    v3 = np.vstack([v, [[100.0, 0, 0]]])
    assert energy.mean_fluctuant_kinetic_energy(v3, 2.0, alive=[True, True, False]) == pytest.approx(2.0)


def test_isotropic_gaussian_velocities():
    # each component N(0, s^2): <|v - v_bar|^2> = 3 s^2 (N large) -> E_K = 3 m s^2
    rng = np.random.default_rng(6)
    s, m = 0.2, 0.003
    v = rng.normal(0.0, s, size=(200_000, 3)) + [0.0, 0.0, 1.5]
    assert energy.mean_fluctuant_kinetic_energy(v, m) == pytest.approx(3 * m * s * s, rel=0.01)


def test_barriers_eq33_34():
    b = energy.potential_barriers(0.01, 0.03, mass=1.0, g=10.0)
    assert b["U_H"] == pytest.approx(0.1) and b["U_V"] == pytest.approx(0.3)
    assert b["U_R"] == pytest.approx(0.1)               # 1 * 10 * (0.015 - 0.005)
    # thesis rods (D = 8.1 mm, L = 11.5..23 mm, rho 2450): U_R < U_H < U_V (eq 3.5)
    L = np.array([23.0, 17.5, 16.0, 14.4, 12.9, 12.2, 11.9, 11.5]) * 1e-3
    bt = energy.potential_barriers(0.0081, L, rho=2450.0)
    assert np.all(bt["U_R"] < bt["U_H"]) and np.all(bt["U_H"] < bt["U_V"])
    D, LL = 0.0081, 0.023
    m = 2450.0 * (math.pi * D ** 2 * (LL - D) / 4 + math.pi * D ** 3 / 6)
    assert bt["mass"][0] == pytest.approx(m, rel=1e-12)
    assert bt["U_V"][0] == pytest.approx(m * 9.81 * LL, rel=1e-12)
    # a sphere (L = D) has the volume pi D^3 / 6
    assert energy.spherocylinder_volume(0.0065, 0.0065) == pytest.approx(math.pi * 0.0065 ** 3 / 6)
    with pytest.raises(ValueError):
        energy.spherocylinder_volume(0.01, 0.005)


def test_peak_of_periodic_energy():
    f = 12.5
    t = np.arange(0, 10 / f, 1 / (f * 400))              # 10 cycles, 400 samples each
    e = 1.0 + np.sin(2 * np.pi * f * t) ** 2               # peaks of 2 J in every cycle
    assert energy.peak_fluctuant_energy(t, e, period=1 / f) == pytest.approx(2.0, abs=1e-4)
    e2 = e.copy()
    e2[1000] = 12.0                                        # one violent collision in cycle 2
    assert energy.peak_fluctuant_energy(t, e2, period=1 / f) == pytest.approx((9 * 2 + 12) / 10, abs=1e-3)
    assert energy.peak_fluctuant_energy(t, e2, statistic="max") == 12.0


def test_phase_diagram_regimes():
    D, L, rho = 0.0081, 0.023, 2450.0
    b = energy.potential_barriers(D, L, rho=rho)
    peaks = np.array([0.5, 2.0, 1.5]) * np.array([b["U_R"], b["U_R"], b["U_V"]])
    pts = energy.phase_diagram_points(peaks, D, L, rho=rho, vor=[0.1, 0.9, 0.4], labels=["a", "b", "c"])
    np.testing.assert_allclose(pts["x"][:2], [0.5, 2.0])
    assert pts["y"][2] == pytest.approx(1.5)
    assert list(pts["regime"]) == ["horizontal", "vertical", "random"]
    # the ray property of Fig 3.13: for one rod geometry y/x = U_R/U_V = (L - D) / (2 L)
    np.testing.assert_allclose(pts["y"] / pts["x"], (L - D) / (2 * L), rtol=1e-12)


def test_plot_phase_diagram(tmp_path, monkeypatch):
    pts = energy.phase_diagram_points([1e-4, 3e-4], 0.0081, 0.023, rho=2450.0, vor=[0.2, 0.8])
    pytest.importorskip("matplotlib")
    out = tmp_path / "pd.png"
    energy.plot_phase_diagram(pts, path=str(out))
    assert out.stat().st_size > 1000
    monkeypatch.setitem(sys.modules, "matplotlib", None)   # simulate a missing matplotlib
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(ImportError, match=r"pip install taichi-dem\[plot\]"):
        energy.plot_phase_diagram(pts)
