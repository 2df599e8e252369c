"""Intersect Length Distribution of voids (thesis §3.6, eq 3.1-3.2) on synthetic views."""
import math

import numpy as np
import pytest

from taichi_dem.analysis import ild


def _row(pattern):
    """'S3 V5 S2' -> bool row."""
    out = []
    for tok in pattern.split():
        out += [tok[0] == "S"] * int(tok[1:])
    return np.array(out, bool)


def test_void_runs_and_classes_on_a_synthetic_image():
    row = _row("V4 S3 V5 S2 V12 S1 V2")      # border voids (4 and 2) are not bounded by solid
    img = np.stack([row, row])
    runs, span = ild.void_runs(img)
    assert sorted(runs.tolist()) == [5, 5, 12, 12]
    assert span == 2 * 23                      # first to last solid pixel: 3+5+2+12+1
    # 1 mm pixels, rods D = 4 mm, L = 10 mm: 5 mm voids are short, 12 mm voids are long
    r = ild.ild_from_image(img, D=0.004, L=0.010, metres_per_pixel=0.001)
    assert r["P_s"] == pytest.approx(5 / 17) and r["P_l"] == pytest.approx(12 / 17)
    assert r["eps"] == pytest.approx(17 / 23)
    assert r["eps_s"] == pytest.approx(5 / 23)            # eq 3.2: eps * P_s
    np.testing.assert_allclose(np.sort(r["lengths"]), [0.005, 0.005, 0.012, 0.012])


def test_voids_shorter_than_d_are_in_neither_class():
    r = ild.ild_probabilities([1.0, 2.0, 3.0, 12.0], D=2.5, L=10.0, porosity=0.4)
    assert r["lambda_t"] == 18.0 and r["lambda_s"] == 3.0 and r["lambda_l"] == 12.0
    assert r["P_s"] + r["P_l"] == pytest.approx(15 / 18)
    assert r["eps_l"] == pytest.approx(0.4 * 12 / 18)
    # boundaries: l = D and l = L are short (D <= l <= L)
    assert ild.ild_probabilities([2.5, 10.0], 2.5, 10.0)["P_s"] == 1.0
    assert math.isnan(ild.ild_probabilities([], 1, 2)["P_s"])


def test_periodic_lines_join_the_seam_and_columns():
    row = _row("V2 S1 V3 S1 V1")
    runs, span = ild.void_runs(row[None], periodic=True)
    assert sorted(runs.tolist()) == [3, 3] and span == 8
    # vertical segments: the transposed image gives the same runs along columns
    runs0, _ = ild.void_runs(row[:, None], axis=0, periodic=True)
    assert sorted(runs0.tolist()) == [3, 3]


def test_capsule_cuts():
    r = 0.004
    # horizontal rod from x = 0 to x = 0.02 (axis z = 0.01): cut through its axis = full length
    a, b = np.array([[0.004, 0.01]]), np.array([[0.016, 0.01]])
    np.testing.assert_allclose(ild.capsule_line_intervals(0.01, a, b, r), [[0.0, 0.02]], atol=1e-12)
    # off the axis by dz: the rounded ends shorten the cut by r - sqrt(r^2 - dz^2) each
    dz = 0.003
    w = math.sqrt(r * r - dz * dz)
    np.testing.assert_allclose(ild.capsule_line_intervals(0.01 + dz, a, b, r),
                               [[0.004 - w, 0.016 + w]], atol=1e-12)
    assert np.isnan(ild.capsule_line_intervals(0.02, a, b, r)).all()
    # vertical rod: width 2 r along its shaft; rod at 45 deg through its centre: 2 r / sin 45
    av, bv = np.array([[0.05, 0.0]]), np.array([[0.05, 0.02]])
    np.testing.assert_allclose(ild.capsule_line_intervals(0.01, av, bv, r), [[0.046, 0.054]], atol=1e-12)
    s = 0.01 / math.sqrt(2)
    ad, bd = np.array([[-s, -s]]), np.array([[s, s]])
    cut = ild.capsule_line_intervals(0.0, ad, bd, r)[0]
    assert cut[1] - cut[0] == pytest.approx(2 * r * math.sqrt(2), abs=1e-12)
    # a sphere (a = b)
    np.testing.assert_allclose(ild.capsule_line_intervals(0.0, [[1.0, 0.0]], [[1.0, 0.0]], 0.5),
                               [[0.5, 1.5]], atol=1e-12)


def test_line_sampling_of_rods_and_periodic_seam():
    D, L = 0.0081, 0.023
    r, h = D / 2, (L - D) / 2
    # three horizontal rods on one row, centres at x = 0.0115, 0.05, 0.1 (tips at +-L/2)
    c = np.array([[0.0115, 0, 0.01], [0.05, 0, 0.01], [0.1, 0, 0.01]])
    ax = np.tile([1.0, 0, 0], (3, 1))
    res = ild.ild_from_particles(c, ax, h, r, [0.01], D, L)
    np.testing.assert_allclose(np.sort(res["lengths"]), [0.05 - 0.0115 - L, 0.1 - 0.05 - L], atol=1e-12)
    assert res["P_s"] == pytest.approx(0.0155 / (0.0155 + 0.027))   # 15.5 mm short, 27 mm long
    # periodic width 0.12: the seam void from 0.1115 round to 0.12 + 0 = 0.0085 (D <= l <= L)
    res_p = ild.ild_from_particles(c, ax, h, r, [0.01], D, L, periodic_width=0.12)
    np.testing.assert_allclose(np.sort(res_p["lengths"]), [0.0085, 0.0155, 0.027], atol=1e-12)
    assert res_p["eps"] == pytest.approx((0.0085 + 0.0155 + 0.027) / 0.12)


def test_image_and_line_sampling_agree():
    rng = np.random.default_rng(8)
    D, L = 0.008, 0.02
    r, h = D / 2, (L - D) / 2
    n = 12
    c = np.column_stack([np.linspace(0.01, 0.2, n), np.zeros(n), rng.uniform(0.01, 0.03, n)])
    th = rng.uniform(0, math.pi, n)
    ax = np.column_stack([np.cos(th), np.zeros(n), np.sin(th)])
    s = 2.5e-5                                             # 25 um pixels
    xs = np.arange(0, 0.22, s) + s / 2
    zline = 0.02
    a, b = c - h * ax, c + h * ax
    # rasterise one row independently: distance from pixel centres to each segment <= r
    P = np.stack([xs, np.full_like(xs, zline)], axis=1)
    A, B = a[:, [0, 2]], b[:, [0, 2]]
    t = np.clip(np.einsum("pk,nk->pn", P, B - A) - np.einsum("nk,nk->n", A, B - A), 0, None)
    t = np.minimum(t / np.einsum("nk,nk->n", B - A, B - A), 1.0)
    closest = A[None] + t[..., None] * (B - A)[None]
    solid = (np.linalg.norm(P[:, None, :] - closest, axis=2) <= r).any(axis=1)
    from_img = ild.ild_from_image(solid[None], D, L, s)
    from_lines = ild.ild_from_particles(c, ax, h, r, [zline], D, L)
    li, ll = np.sort(from_img["lengths"]), np.sort(from_lines["lengths"])
    assert li.size == ll.size and li.size > 0
    np.testing.assert_allclose(li, ll, atol=2 * s)


def test_rebound_frames_on_a_sinusoidal_height():
    f = 12.5
    t = np.arange(0, 4 / f, 1 / (f * 100))                  # 4 cycles, 100 frames each
    H = 0.06 + 0.02 * np.sin(2 * np.pi * f * t)
    # below 70 mm and decreasing: sin < 1/2 and cos < 0 -> phase in (5 pi / 6, 3 pi / 2)
    idx = ild.rebound_frames(t, H, threshold=0.07, one_per_rebound=False)
    ph = (2 * np.pi * f * t[idx]) % (2 * np.pi)
    assert np.all((ph > 5 * np.pi / 6 - 1e-9) & (ph <= 3 * np.pi / 2 + 0.07))
    one = ild.rebound_frames(t, H, threshold=0.07)
    assert one.size == 4                                       # one rebound per cycle
    ph1 = (2 * np.pi * f * t[one]) % (2 * np.pi)
    np.testing.assert_allclose(ph1, 3 * np.pi / 2, atol=2 * np.pi / 100 + 1e-9)
    # container phase helper
    sel = ild.frames_at_phase(t, f, 3 * np.pi / 2, tol_rad=1e-6)
    np.testing.assert_array_equal(sel, [75, 175, 275, 375])
