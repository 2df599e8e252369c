"""The vending-machine canister of thesis ch. 5 (Table 5.2, §5.5.2) as triangles, in pure NumPy.

Figure 5.1 is not in the text; this is the simplest geometry consistent with Table 5.2 and §5.5.2,
every dimension a parameter of the scene (``scenes/canister.py``). Frame: x along the coil axis from
the back of the throat (x = 0) to the outlet, y across the depth, z up; the throat's bottom at z = 0.

- The side walls y = 0 and y = depth are flat ("this simplification makes the longer sidewalls
  straight", §5.5.2) and are analytic planes of the scene, not triangles. In simulation the depth is
  the throat diameter (23 mm), so they touch the throat along its axis height. A deeper canister (the
  real one: 48 mm, Table 5.2) has converging walls instead below z_c: "the real canister sidewalls
  converge to the throat with a 10° angle" (§5.5.2), planes ``side_wall_angle`` from the vertical
  from the throat's rim (its axis height) up to the side walls, over the canister's length (above the
  shoulders outside the throat).
- The throat: a half cylinder of the throat radius below its axis (z = R), x in [0, L_T]; above the
  axis the side walls bound it. Its back wall (x = 0) closes it up to the throat's top (z = 2R).
- Shoulders: two planes at ``shoulder_angle`` (50°) from the horizontal, rising from the throat's
  ends at height ``shoulder_foot`` (H_S = 15 mm of Table 5.2 read as the height of the shoulders'
  foot above the top of the throat, our choice: Table 5.2 gives the number, not where it is
  measured) to the canister's end walls, which are vertical up to the lid at ``height``. The
  canister's length (220 mm) is centred on the throat.
  Between the throat's top and the shoulders' foot the throat's end walls are vertical.
- The outlet: a full cylinder of the throat's diameter through the front wall, x in [L_T, L_T + L_OC];
  at the front wall the throat's rectangular upper half meets the tube's round one (two corner
  pieces of wall); at its exit the weir, a plate from the tube's bottom up to ``weir_height``.
- The inserts (screws 1-4, Table 5.3): surfaces of revolution about the coil axis (normals outward).

Each piece returns (vertices (V,3), faces (T,3)) with every face's normal (right hand on its vertex
order) pointing to where the beads are.
"""
from __future__ import annotations

import math

import numpy as np


def _quad(a, b, c, d):
    """Two triangles of the quad a b c d (counter-clockwise seen from the side the normal points to)."""
    return [(a, b, c), (a, c, d)]


def _mesh(tris):
    """(vertices, faces) of a list of triangles given by their corner coordinates."""
    v = np.asarray(tris, float).reshape(-1, 3)
    return v, np.arange(len(v)).reshape(-1, 3)


def _orient(tris, inside_point):
    """Flip each triangle whose normal points away from ``inside_point`` (the side beads live on)."""
    out = []
    p = np.asarray(inside_point, float)
    for a, b, c in tris:
        a, b, c = (np.asarray(x, float) for x in (a, b, c))
        n = np.cross(b - a, c - a)
        out.append((a, c, b) if np.dot(n, p - a) < 0 else (a, b, c))
    return out


def body_profile(g: dict) -> np.ndarray:
    """Corners (x, z) of the canister's side outline above the throat, back to front (m)."""
    R, LT, ang = g["throat_radius"], g["throat_length"], math.radians(g["shoulder_angle"])
    over = 0.5 * (g["length"] - LT)                   # how far the body reaches beyond each throat end
    z_foot = 2 * R + g["shoulder_foot"]
    z_sh = z_foot + over * math.tan(ang)
    if z_sh > g["height"]:
        raise ValueError(f"the shoulders reach z = {z_sh:.4g} m, above the canister's height {g['height']:.4g} m")
    return np.array([(0.0, 2 * R), (0.0, z_foot), (-over, z_sh), (-over, g["height"]), (LT + over, g["height"]),
                     (LT + over, z_sh), (LT, z_foot), (LT, 2 * R)])


def converging_top(g: dict) -> float:
    """z (m) where the converging walls of a canister deeper than its throat meet the side walls
    (the throat's axis height when it is not deeper)."""
    R, D = g["throat_radius"], g["depth"]
    if D <= 2 * R * (1 + 1e-9):
        return R
    return R + (0.5 * D - R) / math.tan(math.radians(g["side_wall_angle"]))


def free_half_depth(g: dict, z):
    """Half the free width across the depth (m) at height(s) z above the throat's top: D/2, or less
    between the converging walls."""
    R, D = g["throat_radius"], g["depth"]
    z = np.asarray(z, float)
    if D <= 2 * R * (1 + 1e-9):
        return np.full(z.shape, 0.5 * D)
    return np.minimum(0.5 * D, R + (z - R) * math.tan(math.radians(g["side_wall_angle"])))


def _converging(g: dict, h: float):
    """Triangles of the converging walls of a canister deeper than its throat: from the throat's rim
    (y = D/2 -+ R at its axis height) up to the side walls at :func:`converging_top`, over the throat
    (its rim's stations: the edges are shared) and, above the shoulders' foot, over the rest of the
    canister's length."""
    R, LT, D = g["throat_radius"], g["throat_length"], g["depth"]
    yc, over = 0.5 * D, 0.5 * (g["length"] - LT)
    z_c, z_foot = converging_top(g), body_profile(g)[1, 1]
    zs = np.concatenate([_stations(R, min(z_foot, z_c), h)[:-1], _stations(min(z_foot, z_c), z_c, h)])
    pieces = [(_stations(0.0, LT, h), zs)]
    if z_c > z_foot:
        upper = zs[zs >= z_foot - 1e-12]
        pieces += [(_stations(-over, 0.0, h), upper), (_stations(LT, LT + over, h), upper)]
    tris = []
    for sgn in (-1.0, 1.0):
        for xs, zz in pieces:
            ys = yc + sgn * free_half_depth(g, zz)
            for k in range(len(zz) - 1):
                for xa, xb in zip(xs[:-1], xs[1:]):
                    tris += _quad((xa, ys[k], zz[k]), (xb, ys[k], zz[k]), (xb, ys[k + 1], zz[k + 1]),
                                  (xa, ys[k + 1], zz[k + 1]))
    return _orient(tris, (0.5 * LT, yc, z_c))


def _stations(a: float, b: float, h: float) -> np.ndarray:
    """Points from a to b at most h apart (both ends included)."""
    return np.linspace(a, b, max(1, int(math.ceil(abs(b - a) / h - 1e-9))) + 1)


def body_mesh(g: dict, n_around: int = 48, h: float = 0.004):
    """Triangles of the canister: back and front walls of the throat, shoulders, end walls, lid, the
    throat's half cylinder, the outlet tube, the front wall's corner pieces and the weir. No triangle
    is longer than ``h`` (m) along the canister (a triangle is binned in every cell it spans), and
    every edge two pieces share has the same vertices on both sides (no T-junctions)."""
    R, LT, LO, D = g["throat_radius"], g["throat_length"], g["outlet_length"], g["depth"]
    yc, zc = 0.5 * D, R
    tris = []
    prof = body_profile(g)
    centre = (0.5 * LT, yc, 0.5 * (prof[0, 1] + g["height"]))
    upper = []
    for (x0, z0), (x1, z1) in zip(prof[:-1], prof[1:]):     # walls of the body: profile pieces x 2 strips
        n = len(_stations(0.0, math.hypot(x1 - x0, z1 - z0), h)) - 1
        xs, zs = np.linspace(x0, x1, n + 1), np.linspace(z0, z1, n + 1)
        for k in range(n):
            for ya, yb in ((0.0, yc), (yc, D)):
                upper += _quad((xs[k], ya, zs[k]), (xs[k + 1], ya, zs[k + 1]), (xs[k + 1], yb, zs[k + 1]),
                               (xs[k], yb, zs[k]))
    tris += _orient(upper, centre)
    if D > 2 * R * (1 + 1e-9):
        tris += _converging(g, h)
    half = np.linspace(math.pi, 2 * math.pi, n_around // 2 + 1)   # the lower half circle, y from 0 to D
    ring = [(yc + R * math.cos(a), zc + R * math.sin(a)) for a in half]
    trough = []
    xs = _stations(0.0, LT, h)
    for (y0, z0), (y1, z1) in zip(ring[:-1], ring[1:]):
        for xa, xb in zip(xs[:-1], xs[1:]):
            trough += _quad((xa, y0, z0), (xb, y0, z0), (xb, y1, z1), (xa, y1, z1))
    tris += _orient_radial(trough, (yc, zc), inward=True)
    back = [((0, yc, zc), (0, y0, z0), (0, y1, z1)) for (y0, z0), (y1, z1) in zip(ring[:-1], ring[1:])]
    back += [((0, yc, zc), (0, D, zc), (0, D, 2 * R)), ((0, yc, zc), (0, D, 2 * R), (0, yc, 2 * R)),
             ((0, yc, zc), (0, yc, 2 * R), (0, 0, 2 * R)), ((0, yc, zc), (0, 0, 2 * R), (0, 0, zc))]
    tris += _orient(back, (1.0, yc, zc))
    full = np.linspace(0.0, 2 * math.pi, n_around + 1)
    circle = [(yc + R * math.cos(a), zc + R * math.sin(a)) for a in full]
    tube = []
    xs = _stations(LT, LT + LO, h)
    for (y0, z0), (y1, z1) in zip(circle[:-1], circle[1:]):
        for xa, xb in zip(xs[:-1], xs[1:]):
            tube += _quad((xa, y0, z0), (xb, y0, z0), (xb, y1, z1), (xa, y1, z1))
    tris += _orient_radial(tube, (yc, zc), inward=True)
    top = np.linspace(0.0, math.pi, n_around // 2 + 1)             # the tube's upper half, y from D to 0
    arc = [(yc + R * math.cos(a), zc + R * math.sin(a)) for a in top]
    corners = []
    for corner, pts in (((D, 2 * R), [p for p in arc if p[0] >= yc - 1e-15]),
                        ((0.0, 2 * R), [p for p in arc if p[0] <= yc + 1e-15])):
        for (y0, z0), (y1, z1) in zip(pts[:-1], pts[1:]):
            corners.append(((LT, corner[0], corner[1]), (LT, y0, z0), (LT, y1, z1)))
    tris += _orient([t for t in corners if _area(t) > 0], (LT - 1.0, yc, zc))
    h = g["weir_height"]
    if h > 0:                                                # the circular segment below z = h
        a0 = math.asin(max(-1.0, min(1.0, (h - zc) / R)))
        seg = np.linspace(math.pi - a0, 2 * math.pi + a0, n_around // 2 + 1)
        pts = [(yc + R * math.cos(a), zc + R * math.sin(a)) for a in seg]
        weir = [((LT + LO, *pts[0]), (LT + LO, *p), (LT + LO, *q)) for p, q in zip(pts[1:-1], pts[2:])]
        tris += _orient([t for t in weir if _area(t) > 0], (LT, yc, zc))
    return _mesh(tris)


def _area(t):
    a, b, c = (np.asarray(x, float) for x in t)
    return 0.5 * float(np.linalg.norm(np.cross(b - a, c - a)))


def _orient_radial(tris, centre_yz, inward: bool):
    """Orient triangles of a surface of revolution about the x axis through ``centre_yz``: normals
    towards the axis (inward, the inside of a tube) or away from it (an insert)."""
    out = []
    cy, cz = centre_yz
    for a, b, c in tris:
        a, b, c = (np.asarray(x, float) for x in (a, b, c))
        n = np.cross(b - a, c - a)
        m = (a + b + c) / 3.0
        to_axis = np.array([0.0, cy - m[1], cz - m[2]])
        want = 1.0 if inward else -1.0
        out.append((a, c, b) if want * np.dot(n, to_axis) < 0 else (a, b, c))
    return out


def revolution_mesh(x, radius, centre_yz, n_around: int = 32, caps: bool = True, h: float | None = None):
    """Outer surface of a solid of revolution about the x axis through ``centre_yz``: radius(x) given
    at the stations x (m; with ``h``, more stations in between, at most h apart, the radius linear
    between the given ones), normals outward; flat end caps where the radius is > 0."""
    x = np.asarray(x, float)
    r = np.asarray(radius, float)
    if h is not None and len(x) > 1:
        fine = np.unique(np.concatenate([_stations(a, b, h) for a, b in zip(x[:-1], x[1:])]))
        r = np.interp(fine, x, r)
        x = fine
    cy, cz = centre_yz
    ang = np.linspace(0.0, 2 * math.pi, n_around + 1)
    tris = []
    for k in range(len(x) - 1):
        for a0, a1 in zip(ang[:-1], ang[1:]):
            p = [(x[k], cy + r[k] * math.cos(a), cz + r[k] * math.sin(a)) for a in (a0, a1)]
            q = [(x[k + 1], cy + r[k + 1] * math.cos(a), cz + r[k + 1] * math.sin(a)) for a in (a0, a1)]
            tris += [t for t in _quad(p[0], q[0], q[1], p[1]) if _area(t) > 1e-18]
    tris = _orient_radial(tris, centre_yz, inward=False)
    if caps:
        for k, outward in ((0, -1.0), (len(x) - 1, 1.0)):
            if r[k] > 0:
                c = (x[k], cy, cz)
                rim = [(x[k], cy + r[k] * math.cos(a), cz + r[k] * math.sin(a)) for a in ang]
                cap = [(c, p, q) for p, q in zip(rim[:-1], rim[1:])]
                tris += _orient(cap, (x[k] + outward, cy, cz))
    return _mesh(tris)


def insert_mesh(g: dict, screw: int, n_around: int = 32, h: float = 0.004):
    """The static insert of screw 1-4 (Table 5.3, Fig 5.2) as a solid of revolution about the coil
    axis, or None. "The upstream section of all the screws is filled by a full cylinder whose length
    is 27 mm" (§5.3.1; screw 4 has none, Table 5.3): screws 1-3 start with a cylinder of the coil's
    inner radius (CR - WR) over ``cylinder_length``. Screws 2 and 4: a cone from that radius down to
    ``cone_radius_front`` at the throat's end (screw 2 from the cylinder's end on, screw 4 over the
    whole throat). Screw 3: a core after the cylinder whose free cross-section pi (R_c^2 - r(x)^2)
    grows linearly to the full inner section at the throat's end, r(x) = R_c sqrt(1 - (x - L_c) /
    (L_T - L_c)) ("a transport volume linearly increasing with coil length", §5.3.2)."""
    R, LT = g["throat_radius"], g["throat_length"]
    yc, zc = 0.5 * g["depth"], R
    Rc = g["coil_radius"] - g["wire_radius"]
    Lc = g["cylinder_length"]
    # one profile, one surface: a cylinder and the cone or core after it meet along a ring that must join
    # two faces, not four (two sides and the two end caps between them)
    x, r = [], []
    if screw in (1, 2, 3) and Lc > 0:
        x, r = [0.0, Lc], [Rc, Rc]
    if screw in (2, 4):
        x0 = Lc if screw == 2 and Lc > 0 else 0.0
        x, r = (x if x0 > 0 else []) + [x0, LT], (r if x0 > 0 else []) + [Rc, g["cone_radius_front"]]
    if screw == 3:
        xs = np.linspace(Lc, LT, 13)
        rs = Rc * np.sqrt(np.clip(1.0 - (xs - Lc) / (LT - Lc), 0.0, 1.0))
        x, r = x + xs.tolist(), r + rs.tolist()
    if not x:
        return None
    keep = np.r_[True, np.diff(x) > 0]                  # a station given twice (the cylinder's end) once
    return revolution_mesh(np.asarray(x)[keep], np.asarray(r)[keep], (yc, zc), n_around, h=h)


def insert_profile(g: dict, screw: int):
    """(x, r) stations of screw ``screw``'s insert (m), or None: the outline of :func:`insert_mesh`."""
    LT, Lc = g["throat_length"], g["cylinder_length"]
    Rc = g["coil_radius"] - g["wire_radius"]
    x, r = [], []
    if screw in (1, 2, 3) and Lc > 0:
        x, r = [0.0, 0.0, Lc], [0.0, Rc, Rc]
    if screw == 2:
        x, r = x + [LT, LT], r + [g["cone_radius_front"], 0.0]
    if screw == 4:
        x, r = [0.0, 0.0, LT, LT], [0.0, Rc, g["cone_radius_front"], 0.0]
    if screw == 3:
        xs = np.linspace(Lc, LT, 13)
        x, r = x + xs.tolist(), r + (Rc * np.sqrt(np.clip(1.0 - (xs - Lc) / (LT - Lc), 0.0, 1.0))).tolist()
    if screw == 1 and Lc > 0:
        x, r = x + [Lc], r + [0.0]
    return (np.array(x), np.array(r)) if x else None


def outline_segments(g: dict, screw: int | None = None) -> list:
    """3-D segments (m) that draw the canister in a side view: its profile at the front side wall,
    the throat's and outlet's outlines, the weir and (``screw``) the insert's silhouette."""
    R, LT, LO, D = g["throat_radius"], g["throat_length"], g["outlet_length"], g["depth"]
    prof = body_profile(g)
    segs = []
    for y in (0.0, D):
        segs += [((x0, y, z0), (x1, y, z1)) for (x0, z0), (x1, z1) in zip(prof[:-1], prof[1:])]
    segs += [((0, 0, 0), (LT + LO, 0, 0)), ((0, 0, 0), (0, 0, 2 * R)), ((LT + LO, 0, 0), (LT + LO, 0, g["weir_height"])),
             ((LT, 0, 2 * R), (LT + LO, 0, 2 * R)), ((LT + LO, 0, 2 * R), (LT + LO, 0, 2 * R - 0.2 * R))]
    prof = insert_profile(g, screw) if screw is not None else None
    if prof is not None:
        xs, rs = prof
        yc, zc = 0.5 * D, R
        for sgn in (1.0, -1.0):
            segs += [((x0, yc, zc + sgn * r0), (x1, yc, zc + sgn * r1))
                     for x0, x1, r0, r1 in zip(xs[:-1], xs[1:], rs[:-1], rs[1:])]
    return [[list(map(float, a)), list(map(float, b))] for a, b in segs]
