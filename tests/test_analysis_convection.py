"""Time-to-surface of a tracer and convection direction in a box (thesis §2.4.3, §2.5.2)."""
import numpy as np
import pytest

from taichi_dem.analysis import convection as cv

BOX = (0.0, 0.193, 0.0, 0.057)          # cereal box footprint, long along x


def _grid(nx=40, ny=12, nz=5):
    xs = np.linspace(0.002, 0.191, nx)
    ys = np.linspace(0.002, 0.055, ny)
    zs = np.linspace(0.01, 0.2, nz)
    return np.array(np.meshgrid(xs, ys, zs, indexing="ij")).reshape(3, -1).T


def _field(p, band=0.01, corner=0.02):
    """Downward 1 cm/s at the short walls, 0.5 cm/s down at the large walls away from the
    corners, 2 cm/s up in the central slab, zero elsewhere."""
    x, y = p[:, 0], p[:, 1]
    dx = np.minimum(x, 0.193 - x)
    dy = np.minimum(y, 0.057 - y)
    vz = np.zeros(len(p))
    vz[(dx < band) & (dy > corner)] = -0.01
    vz[(dy < band) & (dx > corner)] = -0.005
    vz[(np.abs(x - 0.0965) < corner) & (dy >= band)] = 0.02
    v = np.zeros_like(p)
    v[:, 2] = vz
    return v


def test_convection_pattern_down_at_walls_up_at_centre():
    p = _grid()
    v = _field(p)
    r = cv.convection_direction(p, v, BOX, wall_band=0.01, corner_exclusion=0.02)
    assert r["short_walls"] == pytest.approx(-0.01, abs=1e-12)
    assert r["large_walls"] == pytest.approx(-0.005, abs=1e-12)
    assert r["centre"] == pytest.approx(0.02, abs=1e-12)
    assert (r["short_wall_direction"], r["large_wall_direction"], r["centre_direction"]) == ("DW", "DW", "UW")
    assert r["summary"] == "down at short walls, down at large walls, up at centre"
    assert min(r["n_short_walls"], r["n_large_walls"], r["n_centre"]) > 0


def test_container_motion_is_removed_and_frames_are_pooled():
    p = _grid()
    v = _field(p)
    vib = np.array([0.3, -0.3])                        # container velocity in two frames
    pf, vf = np.stack([p, p]), np.stack([v, v])
    vf[..., 2] += vib[:, None]
    r = cv.convection_direction(pf, vf, BOX, 0.01, 0.02, container_vz=vib)
    assert r["large_walls"] == pytest.approx(-0.005, abs=1e-12)
    assert r["centre"] == pytest.approx(0.02, abs=1e-12)


def test_box_long_along_y_is_handled_by_symmetry():
    p = _grid()
    v = _field(p)
    ps = p[:, [1, 0, 2]]                               # swap x and y
    r = cv.convection_direction(ps, v, (0.0, 0.057, 0.0, 0.193), 0.01, 0.02)
    assert r["large_walls"] == pytest.approx(-0.005, abs=1e-12)
    assert r["short_walls"] == pytest.approx(-0.01, abs=1e-12)
    # a weak flow below eps is reported as no flow
    r2 = cv.convection_direction(p, v * 0.01, BOX, 0.01, 0.02, eps=1e-4)
    assert r2["large_wall_direction"] == "-" and r2["centre_direction"] == "UW"


def test_tracer_time_to_surface():
    # 100 bed particles fixed with tops at 0.1 m, one tracer rising at 1 mm/s from z = 0.05 m
    r = 0.0036
    t = np.arange(0.0, 60.0, 0.5)
    zb = np.full((t.size, 100), 0.1 - r)
    ztr = 0.05 + 1e-3 * t
    z = np.column_stack([zb, ztr])
    tag = np.array([0] * 100 + [7])
    # reaches the surface when ztr + r >= 0.1 - 2 r  ->  t = (0.1 - 3 r - 0.05) / 1e-3 = 39.2 s
    got = cv.tracer_time_to_surface(t, z, tag, 7, r)
    assert got == pytest.approx(39.5, abs=1e-9)          # first frame at or after 39.2 s
    got2 = cv.tracer_time_to_surface(t, z, tag, 7, r, surface=0.1, depth=0.0)
    assert got2 == pytest.approx(np.ceil((0.1 - r - 0.05) / 1e-3 / 0.5) * 0.5, abs=1e-9)
    assert np.isnan(cv.tracer_time_to_surface(t[:20], z[:20], tag, 7, r))
    with pytest.raises(ValueError):
        cv.tracer_time_to_surface(t, z, tag, 99, r)
