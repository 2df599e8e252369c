"""The canister's lateral view (thesis Fig 5.4-5.6): the bead surface read by `profile`, with no options,
from taichi-dem's render of a canister part emptied, its walls, throat and coil drawn in the picture,
against the surface of the beads that were drawn.

The state is made without dynamics: the canister quick preset's bead mix dropped one by one into the
canister's side outline (each resting at its first contact, the lowest of a few drop places), then
everything above a plane sloping at 24 degrees down toward the outlet taken away, so that near the
outlet the surface runs below the coil's crest and the coil stands in the picture above the beads."""
import math

import numpy as np
import pytest

from taichi_dem.analysis import profile as P
from taichi_dem.analysis.imagemeta import write_png
from taichi_dem.scenes import canister as C

ANGLE = 24.0          # deg: the thesis' surface angle of the first doses (§5.5.3)


def deposit(g, radii, rng, tries=5):
    """Centres (n, 3) of spheres of ``radii`` dropped one by one into the canister's side outline (m),
    over the back shoulder and the throat: the throat's floor z = 0 between x = 0 and its length, the
    shoulder beyond (the throat's round bottom is not modelled: a side view does not show it)."""
    R, LT, D = g["throat_radius"], g["throat_length"], g["depth"]
    over = 0.5 * (g["length"] - LT)
    z_foot = 2 * R + g["shoulder_foot"]
    tan_a = math.tan(math.radians(g["shoulder_angle"]))
    sec_a = 1.0 / math.cos(math.radians(g["shoulder_angle"]))
    pos = np.zeros((len(radii), 3))
    for i, r in enumerate(radii):
        x = rng.uniform(-0.5 * over, LT - r, tries)       # toward the back: the high side of the slope
        y = rng.uniform(r, D - r, tries)
        d2 = (pos[None, :i, 0] - x[:, None]) ** 2 + (pos[None, :i, 1] - y[:, None]) ** 2
        s2 = (radii[None, :i] + r) ** 2
        rest = np.where(d2 < s2, pos[None, :i, 2] + np.sqrt(np.clip(s2 - d2, 0, None)), r).max(axis=1, initial=r)
        beyond = np.where(x < r, r - x, np.where(x > LT - r, x - (LT - r), 0.0))   # past a throat end
        floor = np.where(beyond > 0, z_foot + beyond * tan_a + r * sec_a, r)
        z = np.maximum(rest, floor)
        k = int(np.argmin(z))
        pos[i] = (x[k], y[k], z[k])
    return pos


def envelope_top(x, pos, r):
    """Highest bead top z_i + r_i over each abscissa x (m) among the beads reaching over it; NaN where none."""
    over = np.abs(x[:, None] - pos[None, :, 0]) <= r[None, :]
    top = np.where(over, (pos[:, 2] + r)[None, :], -np.inf).max(axis=1)
    return np.where(np.isfinite(top), top, np.nan)


@pytest.fixture(scope="module")
def lateral(taichi_opts, tmp_path_factory):
    from taichi_dem.engine import runtime
    from taichi_dem.render.colors import colors_for
    from taichi_dem.render.renderer import render_frame

    runtime.ensure(precision="f32", **taichi_opts)
    v = {p.name: p.default for p in C.PARAMS}
    v.update(C.PRESETS["quick"])
    rng = np.random.default_rng(4)
    model = C.build(v, rng)                                  # the picture's walls and coil
    g = C.geometry(v)
    r, _ = C._bead_radii(dict(v, fill_mass=0.1), rng)
    pos = deposit(g, r, rng)
    x_out = g["throat_length"]
    plane = 0.4 * g["throat_radius"] + math.tan(math.radians(ANGLE)) * (x_out - pos[:, 0])
    keep = pos[:, 2] + r <= plane
    pos, r = pos[keep], r[keep]
    tags = C.tags_by_height_layers(pos[:, 2], r ** 3, 4)
    img, meta = render_frame(pos, None, r, None, colors_for("tag", tag=tags), view="side", width=1200, height=700,
                             container=model.container)
    path = str(tmp_path_factory.mktemp("canister_view") / "lateral.png")
    write_png(path, img, meta)
    return path, pos, r, g


def test_surface_from_the_picture_is_the_beads_surface(lateral):
    path, pos, r, g = lateral
    prof = P.profile_image(path)                             # no options: scale and walls from the metadata
    x, z = np.asarray(prof["x"]), np.asarray(prof["z"])
    top = envelope_top(x, pos, r)
    d = 2 * float(np.mean(r))
    has = np.isfinite(top)
    found = has & np.isfinite(z)
    assert found.sum() >= 0.95 * has.sum(), (found.sum(), has.sum())    # measured: 439 of 446 columns
    err = np.abs(z[found] - top[found])
    assert np.median(err) < 0.25 * d and np.percentile(err, 90) < d      # measured: 0.11 d and 0.34 d
    stray = np.isfinite(z) & ~has
    if stray.any():      # no surface where no bead is, but for the antialiased pixels at the material's ends
        gap = np.min(np.abs(x[stray][:, None] - x[has][None, :]), axis=1)
        assert gap.max() < d, x[stray][gap >= d]
    assert not prof["warnings"]


def test_surface_under_the_coil_is_read_and_the_angle_is_the_slope(lateral):
    """Between the slope's foot and the outlet the coil stands above the beads: there the profile is
    the beads' (not the wire's crest, not left out), and the fitted angle over the slope is the
    beads' surface angle to 1 degree."""
    path, pos, r, g = lateral
    R, LT = g["throat_radius"], g["throat_length"]
    d = 2 * float(np.mean(r))
    prof = P.profile_image(path)
    x, z = np.asarray(prof["x"]), np.asarray(prof["z"])
    top = envelope_top(x, pos, r)
    under = np.isfinite(top) & (top < 2 * R - 2 * d) & (x > 0.5 * LT) & (x < LT - d)  # the coil above the beads
    assert under.sum() > 40
    zu = z[under]
    assert np.isfinite(zu).mean() > 0.9
    assert np.nanmax(np.abs(zu - top[under])) < 1.5 * d            # measured: 0.72 d over 109 columns
    slope = np.isfinite(top) & (x > 0.2 * LT) & (x < LT - 2 * d)
    truth = math.degrees(math.atan(np.polyfit(x[slope], top[slope], 1)[0]))
    assert truth == pytest.approx(-ANGLE, abs=1.0)                       # the state is what it should be
    fit = P.profile_image(path, x_range=(0.2 * LT, LT - 2 * d))
    assert fit["angle_deg"] == pytest.approx(truth, abs=1.0)          # measured: -23.22 vs -23.24 deg
    assert fit["angle_err_deg"] < 1.0
