"""The canister's surface from positions (analysis/canister_surface.py) against closed forms."""
import math

import numpy as np
import pytest

from taichi_dem.analysis.canister_surface import surface_top, times_at_fractions


def test_the_surface_of_one_bead_is_its_silhouette():
    x = np.linspace(-0.002, 0.002, 81)
    top = surface_top(x, [[0.0, 0.3, 0.01]], [0.001])
    inside = np.abs(x) <= 0.001
    assert np.allclose(top[inside], 0.01 + np.sqrt(0.001 ** 2 - x[inside] ** 2), rtol=0, atol=1e-15)
    assert np.all(np.isnan(top[~inside]))


def test_beads_along_a_slope_give_its_angle():
    """Touching beads whose centres lie on a line at 20 degrees: the silhouette's fitted slope is the
    line's (its scallops are periodic and average out over whole beads)."""
    r, a = 0.001, math.radians(20.0)
    s = np.arange(0, 60) * 2 * r
    pos = np.stack([s * math.cos(a), np.zeros_like(s), s * math.sin(a)], axis=1)
    x = np.linspace(pos[5, 0], pos[55, 0], 2001)
    top = surface_top(x, pos, np.full(len(s), r))
    assert math.degrees(math.atan(np.polyfit(x, top, 1)[0])) == pytest.approx(20.0, abs=0.05)


def test_times_at_fractions_of_a_ramp():
    t = np.linspace(0.0, 10.0, 11)
    poured = 0.02 * np.clip(t - 2.0, 0.0, None)            # kg, from t = 2 s at 20 g/s
    got = times_at_fractions(t, poured, 0.2, [0.05, 0.5, 0.75, 1.0])
    assert np.allclose(got[:3], [2.5, 7.0, 9.5], rtol=0, atol=1e-12)
    assert math.isnan(got[3])                                 # 0.16 kg poured by the end: 0.2 never reached
