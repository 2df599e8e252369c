"""Image analysis on Taichi renders against the particle state they were rendered from.

1. A bed of spheres (a mound built by ballistic deposition: each sphere dropped at a random
   place sticks where it first touches the floor or another sphere) in a box, rendered in side
   view with the box outline: the image's top surface (:mod:`analysis.profile`, scale from the
   PNG metadata) against the top surface computed from the positions, per image column the
   highest point of any sphere over it, z_i + sqrt(r_i^2 - (x - x_i)^2). Required: within one
   particle diameter everywhere; measured: well under a pixel but for the columns at a sphere's
   flank (a steep silhouette edge), a few pixels at most.
2. Rods (spherocylinders, L/D = 4) at known orientations in planes parallel to the side view's
   image plane (so the image angle is the 3-D angle with the horizontal), on a jittered grid at
   random depths, a tenth of them with a second rod touching them (side by side or crossing
   behind): the mean angle with the horizontal from the image (:mod:`analysis.rod_angle`)
   against the mean from the quaternions (:mod:`analysis.rods`). Required: within 3 degrees.
"""
import math

import numpy as np
import pytest

from taichi_dem.analysis import profile as P
from taichi_dem.analysis import rod_angle as RA
from taichi_dem.analysis.imagemeta import write_png
from taichi_dem.analysis.rods import angle_with_horizontal, rod_axis_from_quaternion
from taichi_dem.engine.model import quat_from_axis_np


def ballistic_mound(n, rng, length=0.08, depth=0.02, d_min=0.004, d_max=0.006, tries=6):
    """(positions (n, 3), radii (n,)) of spheres dropped one by one, each stopping at its first contact
    (floor z = 0 or an earlier sphere): of ``tries`` drop places (x triangular about the box centre,
    y uniform) the one where it comes to rest lowest is taken, which makes a mound with slopes instead
    of a ballistic tower."""
    r = rng.uniform(d_min / 2, d_max / 2, n)
    pos = np.zeros((n, 3))
    for i in range(n):
        x = np.clip(length / 2 + rng.triangular(-1, 0, 1, tries) * length / 2, r[i], length - r[i])
        y = rng.uniform(r[i], depth - r[i], tries)
        d2 = (pos[None, :i, 0] - x[:, None]) ** 2 + (pos[None, :i, 1] - y[:, None]) ** 2
        s2 = (r[None, :i] + r[i]) ** 2
        rest = np.where(d2 < s2, pos[None, :i, 2] + np.sqrt(np.clip(s2 - d2, 0, None)), r[i])
        z = np.maximum(rest.max(axis=1, initial=r[i]), r[i])
        k = int(np.argmin(z))
        pos[i] = (x[k], y[k], z[k])
    return pos, r


def silhouette_top(x, pos, r):
    """Highest point of any sphere over each abscissa x (m), z_i + sqrt(r_i^2 - (x - x_i)^2): the exact
    top edge of the side view; NaN where no sphere is."""
    dx = x[:, None] - pos[None, :, 0]
    h2 = r[None, :] ** 2 - dx ** 2
    top = np.where(h2 >= 0, pos[None, :, 2] + np.sqrt(np.clip(h2, 0, None)), -np.inf)
    out = top.max(axis=1)
    return np.where(np.isfinite(out), out, np.nan)


def envelope_top(x, pos, r):
    """Top surface of the bed from the positions: over each abscissa x (m), the highest top z_i + r_i of
    the spheres that reach over it (|x - x_i| <= r_i); NaN where none does."""
    over = np.abs(x[:, None] - pos[None, :, 0]) <= r[None, :]
    top = np.where(over, (pos[:, 2] + r)[None, :], -np.inf).max(axis=1)
    return np.where(np.isfinite(top), top, np.nan)


@pytest.mark.parametrize("seed,outline", [(0, False), (1, False), (0, True)])
def test_bed_profile_matches_top_surface_from_positions(ti_f32, tmp_path, seed, outline):
    """Over the whole top of the bed, that is but the outermost diameter at each side, where the top
    surface turns into the bed's vertical side face: there the segmentation seals the narrow gaps
    between the side beads (or between them and the box's edge line when the outline is drawn), so the
    profile may stand several diameters above the material. Measured over the rest: median 0.3 px."""
    from taichi_dem.render.renderer import render_frame
    from taichi_dem.render.colors import colors_for

    rng = np.random.default_rng(seed)
    L, W = 0.08, 0.02
    pos, r = ballistic_mound(500, rng, L, W)
    top = float((pos[:, 2] + r).max())
    box = {"box": [0.0, L, 0.0, W, 0.0, 1.15 * top]} if outline else None   # front wall transparent
    tags = (pos[:, 2] > np.median(pos[:, 2])).astype(int)           # two coloured layers
    img, meta = render_frame(pos, None, r, None, colors_for("tag", tag=tags), view="side", width=960, height=540,
                             container=box)
    path = str(tmp_path / "bed.png")
    write_png(path, img, meta)
    # scale and origin from the PNG metadata; a 7 x 7 opening removes the container's edge lines (with
    # the default 3 x 3 the box's top edge, joined to the bed by its vertical edges, is taken as the top)
    prof = P.profile_image(path, open_px=3)
    s = prof["metres_per_pixel"]
    x, z = np.asarray(prof["x"]), np.asarray(prof["z"])
    exact = silhouette_top(x, pos, r)
    surface = envelope_top(x, pos, r)
    d = 2 * float(np.mean(r))
    margin = d
    inside = np.isfinite(exact) & (x > margin) & (x < L - margin)
    assert inside.sum() > (L - 2 * margin) / s - 3
    assert np.all(np.isfinite(z[inside])), "no profile where the bed is"
    # the requirement: the image profile is within one particle diameter of the top surface everywhere
    assert np.nanmax(np.abs(z[inside] - surface[inside])) < d
    # and the image misses no material: never below the exact silhouette by more than 2 px; it follows
    # the silhouette to a pixel but for narrow notches between sphere caps, which the segmentation bridges
    below = exact[inside] - z[inside]
    assert below.max() < 2 * s
    err = np.abs(z[inside] - exact[inside])
    assert np.median(err) < 1.0 * s and np.mean(err < 2 * s) > 0.9  # measured: median 0.3 px, 94 % within 2 px


def rods_at_known_angles(rng, n_cols=10, n_rows=6, D=0.003, L=0.012, cell=0.016, n_pairs=7):
    """Rods with axes in x-z planes on a jittered grid; ``n_pairs`` cells get a second rod touching the
    first (alternately parallel side by side, and crossing it one diameter behind). Returns positions,
    quaternions, radius, half shaft, and the pair mask."""
    h = (L - D) / 2
    pos, axes, paired = [], [], []
    cells = [(i, j) for i in range(n_cols) for j in range(n_rows)]
    pair_cells = set(rng.choice(len(cells), n_pairs, replace=False).tolist())
    for k, (i, j) in enumerate(cells):
        t = rng.uniform(0, math.pi)                                  # orientation in the x-z plane
        a = np.array([math.cos(t), 0.0, math.sin(t)])
        c = np.array([(i + 0.5) * cell, rng.uniform(0.0, 0.01), (j + 0.5) * cell])
        c[[0, 2]] += rng.uniform(-0.1, 0.1, 2) * cell
        pos.append(c)
        axes.append(a)
        paired.append(k in pair_cells)
        if k in pair_cells:
            if len(paired) % 2:
                # parallel, side by side, touching along the shaft (in the image too)
                nrm = np.array([-a[2], 0.0, a[0]])
                pos.append(c + D * nrm + 0.3 * h * a)
                axes.append(a)
            else:
                # crossing, one diameter behind: touching in 3-D, an X in the image
                t2 = t + rng.choice([-1, 1]) * rng.uniform(math.radians(40), math.radians(80))
                pos.append(c + np.array([0.0, D, 0.0]))
                axes.append(np.array([math.cos(t2), 0.0, math.sin(t2)]))
            paired.append(True)
    pos, axes = np.array(pos), np.array(axes)
    return pos, quat_from_axis_np(axes), D / 2, h, np.array(paired)


@pytest.mark.parametrize("seed", [0, 1])
def test_rod_mean_angle_from_render_matches_state(ti_f32, seed):
    from taichi_dem.render.renderer import render_frame

    rng = np.random.default_rng(seed)
    pos, q, r, h, paired = rods_at_known_angles(rng)
    n = len(pos)
    assert n >= 60 and paired.sum() >= 14
    img, meta = render_frame(pos, q, np.full(n, r), np.full(n, h), None, view="side", width=1280, height=720)
    true_mean = float(np.mean(angle_with_horizontal(rod_axis_from_quaternion(q))))
    res = RA.rod_angles_from_image(img, meta=meta)
    assert abs(res["mean_angle_deg"] - true_mean) <= 3.0             # measured: 0.01 deg, all 67 rods used
    assert res["count"] >= 50
    assert res["count"] + res["n_flagged"] <= n
