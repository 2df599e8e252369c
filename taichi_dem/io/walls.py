"""The walls of a model as a small surface and line mesh for other tools (the run file's ``/walls``).

Planes become the convex polygon where they cut the run's bounding box (a disc of their ``extent``
where given), the cylinder its side between the box's floor and top, mesh walls their triangles,
coils their centre line. Everything at rest: the vibration's displacement (``/frames/container_offset``)
and turning walls' angles are not applied. Pure NumPy.
"""
from __future__ import annotations

import math

import numpy as np

from ..engine.walls.helix import helix_frame_np, helix_points_np

ROUND = 96          # sides of a cylinder or disc


def run_box(model) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (3,) m: the model's cell domain, else the particles' box, widened to hold the container
    outline and the mesh walls."""
    p = model.particles
    r = float(np.max(p.radius + p.half_shaft)) if p.n else 0.0
    pts = [p.position - r, p.position + r] if p.n else []
    if model.domain is not None:
        pts += [np.asarray(model.domain, float).reshape(2, 3)]
    c = model.container or {}
    if c.get("box") is not None:
        b = [float(v) for v in c["box"]]
        pts.append(np.array([[b[0], b[2], b[4]], [b[1], b[3], b[5]]]))
    for m in model.meshes:
        pts.append(np.asarray(m.vertices, float))
    pts = np.concatenate([np.asarray(a, float).reshape(-1, 3) for a in pts])
    return pts.min(axis=0), pts.max(axis=0)


def plane_polygon(point, normal, lo, hi) -> np.ndarray:
    """Corners (K, 3), in order, of the plane's cut through the box [lo, hi] (K = 0 when it misses)."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    p0 = np.asarray(point, float)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    d = (corners - p0) @ n
    out = [corners[i] for i in range(8) if d[i] == 0]
    for i in range(8):
        for j in range(i + 1, 8):
            if np.count_nonzero(corners[i] != corners[j]) == 1 and d[i] * d[j] < 0:   # an edge it crosses
                out.append(corners[i] + d[i] / (d[i] - d[j]) * (corners[j] - corners[i]))
    if len(out) < 3:
        return np.zeros((0, 3))
    out = np.unique(np.round(np.array(out), 12), axis=0)
    c = out.mean(axis=0)
    u = out[0] - c
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    ang = np.arctan2((out - c) @ v, (out - c) @ u)
    return out[np.argsort(ang)]


def _disc(point, normal, radius) -> np.ndarray:
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    u, v, _ = helix_frame_np(n)
    a = np.linspace(0.0, 2 * math.pi, ROUND, endpoint=False)
    return np.asarray(point, float) + radius * (np.outer(np.cos(a), u) + np.outer(np.sin(a), v))


def wall_geometry(model) -> dict:
    """``{"points" (P,3), "triangles" (T,3) int, "triangle_wall" (T,), "lines" (L,2) int, "line_wall" (L,),
    "names" [str]}``: every wall of ``model`` at rest; ``*_wall`` index into ``names``."""
    lo, hi = run_box(model)
    pts, tris, twall, lines, lwall, names = [], [], [], [], [], []

    def add_points(a):
        k = sum(len(q) for q in pts)
        pts.append(np.asarray(a, float).reshape(-1, 3))
        return k

    def fan(poly, w):
        k = add_points(poly)
        for i in range(1, len(poly) - 1):
            tris.append((k, k + i, k + i + 1))
            twall.append(w)

    for pl in model.planes:
        poly = _disc(pl.point, pl.normal, pl.extent) if pl.extent is not None else \
            plane_polygon(pl.point, pl.normal, lo, hi)
        if len(poly) >= 3:
            names.append(pl.name)
            fan(poly, len(names) - 1)
    if model.cylinder is not None:
        c = model.cylinder
        names.append(c.name)
        a = np.linspace(0.0, 2 * math.pi, ROUND, endpoint=False)
        ring = np.column_stack([c.centre[0] + c.radius * np.cos(a), c.centre[1] + c.radius * np.sin(a)])
        k = add_points(np.vstack([np.column_stack([ring, np.full(ROUND, lo[2])]),
                                  np.column_stack([ring, np.full(ROUND, hi[2])])]))
        for i in range(ROUND):
            j = (i + 1) % ROUND
            tris += [(k + i, k + j, k + ROUND + j), (k + i, k + ROUND + j, k + ROUND + i)]
            twall += [len(names) - 1] * 2
    for m in model.meshes:
        names.append(m.name)
        k = add_points(m.vertices)
        tris += [tuple(int(v) + k for v in f) for f in np.asarray(m.faces)]
        twall += [len(names) - 1] * len(m.faces)
    for co in model.coils:
        names.append(co.name)
        u, v, w = helix_frame_np(np.asarray(co.axis, float))
        n = max(200, int(40 * co.length / co.pitch))
        k = add_points(helix_points_np(co.origin, u, v, w, co.coil_radius, co.pitch, co.length, co.phase,
                                       co.handed, n))
        lines += [(k + i, k + i + 1) for i in range(n - 1)]
        lwall += [len(names) - 1] * (n - 1)
    return dict(points=np.concatenate(pts) if pts else np.zeros((0, 3)),
                triangles=np.asarray(tris, np.int32).reshape(-1, 3), triangle_wall=np.asarray(twall, np.int32),
                lines=np.asarray(lines, np.int32).reshape(-1, 2), line_wall=np.asarray(lwall, np.int32),
                names=names)
