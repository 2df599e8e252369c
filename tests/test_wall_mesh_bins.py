"""Binning a triangle mesh into a uniform grid (engine/walls/mesh_prep.py): every face within reach of a
point is found in its cell's list, in and out of the grid, against brute force over all faces; the lists
in reach against the 27 cells' lists the package used before."""
import numpy as np
import pytest

from taichi_dem.engine.walls.mesh import K, MeshWall
from taichi_dem.engine.walls.mesh_prep import _cells_of_boxes, bin_faces, bin_faces_in_reach, face_cell_ranges, prepare_mesh
from taichi_dem.engine.walls.mesh_shapes import closest_point_on_triangle_np, mesh_contacts_np

TOL64 = 1e-12


def bin_face_neighbourhoods(prepared: dict, lo, cell: float, dims, pad: float = 0.0, max_entries: int = 50_000_000):
    """The package's mesh lists before :func:`bin_faces_in_reach` (kept here as the yardstick). Per cell c of the grid of :func:`bin_faces`, the faces binned in the 27 cells around c (clamped to the
    grid), each once: CSR ``(nb_start (C + 1,), nb_faces)``. A sphere centred in c and no larger than a
    cell then reads one list instead of 27 bins, and a cell with no face near it costs one lookup.

    Order within a list: the order in which a loop over the 27 cells (ix, then iy, then iz ascending, each
    bin's faces ascending, a face taken in the first of those cells that holds it) meets the faces, i.e.
    by (first such cell, face id), so a caller sees the faces in the same order as one walking the bins.
    Cost: one entry per (face, cell of its box grown by one cell), sorted once."""
    dims = tuple(int(d) for d in dims)
    dm = np.asarray(dims, dtype=np.int64)
    cmin, cmax = face_cell_ranges(prepared, lo, cell, dims, pad)
    face, c = _cells_of_boxes(np.maximum(cmin - 1, 0), np.minimum(cmax + 1, dm - 1), max_entries,
                              f"(face, neighbouring cell) entries: cells of {cell} m are too small")
    ncell = dims[0] * dims[1] * dims[2]
    ref = np.maximum(cmin[face], c - 1)                  # the first cell of c's window that holds the face
    cid = (c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2]
    rid = (ref[:, 0] * dims[1] + ref[:, 1]) * dims[2] + ref[:, 2]
    order = np.lexsort((face, rid, cid))
    counts = np.bincount(cid, minlength=ncell)
    nb_start = np.zeros(ncell + 1, dtype=np.int64)
    np.cumsum(counts, out=nb_start[1:])
    return nb_start.astype(np.int32), face[order].astype(np.int32)


def triangle_soup(rng, n, lo, hi):
    c = rng.uniform(lo, hi, (n, 3))
    v = (c[:, None, :] + rng.normal(size=(n, 3, 3)) * rng.uniform(0.02, 0.15, (n, 1, 1))).reshape(-1, 3)
    return v, np.arange(3 * n).reshape(n, 3)


def test_neighbourhood_lists_are_the_27_bins_walked_in_order():
    """Each cell's neighbourhood list is what a walk over the 27 bins around it (ix, iy, iz ascending,
    clamped to the grid, a face taken where first met) meets, in that order: brute force over every cell
    of a grid that faces also overhang."""
    rng = np.random.default_rng(11)
    v, f = triangle_soup(rng, 120, -0.15, 0.75)
    prepared = prepare_mesh(v, f)
    lo, dims = (0.0, 0.0, 0.0), (6, 4, 5)
    for cell, pad in ((0.12, 0.0), (0.2, 0.01)):
        start, ids = bin_faces(prepared, lo, cell, dims, pad)
        nb_start, nb = bin_face_neighbourhoods(prepared, lo, cell, dims, pad)
        assert len(nb_start) == len(start) and nb_start[-1] == len(nb)
        for ix in range(dims[0]):
            for iy in range(dims[1]):
                for iz in range(dims[2]):
                    walk = []
                    for jx in range(max(ix - 1, 0), min(ix + 2, dims[0])):
                        for jy in range(max(iy - 1, 0), min(iy + 2, dims[1])):
                            for jz in range(max(iz - 1, 0), min(iz + 2, dims[2])):
                                cj = (jx * dims[1] + jy) * dims[2] + jz
                                walk += [t for t in ids[start[cj]:start[cj + 1]] if t not in walk]
                    c = (ix * dims[1] + iy) * dims[2] + iz
                    assert nb[nb_start[c]:nb_start[c + 1]].tolist() == walk, (ix, iy, iz)
        assert len(nb) > len(ids)


def test_bins_hold_every_face_within_reach(ti_f64):
    """Every face within ``cell`` of a point is binned in the 27 cells around the point's (clamped) cell,
    also for faces and points outside the grid (brute force over all faces)."""
    rng = np.random.default_rng(5)
    v, f = triangle_soup(rng, 300, -0.2, 1.2)
    prepared = prepare_mesh(v, f)
    lo, cell, dims = (0.0, 0.0, 0.0), 0.1, (10, 10, 10)
    start, ids = bin_faces(prepared, lo, cell, dims)
    assert len(start) == 1001 and start[0] == 0 and start[-1] == len(ids) and np.all(np.diff(start) >= 0)
    per_cell = [ids[start[c]:start[c + 1]] for c in range(1000)]
    assert all(np.all(np.diff(x) > 0) for x in per_cell)
    assert set(ids.tolist()) == set(range(len(f))), "faces outside the grid are clamped in, not lost"
    tri = prepared["tri"]
    pts = rng.uniform(-0.3, 1.3, (400, 3))
    for p in pts:
        q, _ = closest_point_on_triangle_np(p, tri[:, 0], tri[:, 1], tri[:, 2])
        near = set(np.flatnonzero(np.linalg.norm(q - p, axis=1) <= cell).tolist())
        c = np.clip(np.floor((p - lo) / cell).astype(int), 0, 9)
        seen = set()
        for ix in range(max(c[0] - 1, 0), min(c[0] + 2, 10)):
            for iy in range(max(c[1] - 1, 0), min(c[1] + 2, 10)):
                for iz in range(max(c[2] - 1, 0), min(c[2] + 2, 10)):
                    seen.update(per_cell[(ix * 10 + iy) * 10 + iz].tolist())
        assert near <= seen
    # the device query over these bins finds what the brute-force reference finds
    wall = MeshWall(prepared, lo, cell, dims, max_radius=cell)
    out = wall.query(pts, cell)
    for i in range(0, len(pts), 4):
        ref = mesh_contacts_np(pts[i], cell, prepared)
        assert out["count"][i] == len(ref["fid"])
        k = min(K, len(ref["fid"]))
        if len(ref["fid"]) <= K:
            np.testing.assert_array_equal(out["fid"][i, :k], ref["fid"])
            np.testing.assert_allclose(out["gap"][i, :k], ref["gap"], atol=TOL64, rtol=0)


@pytest.mark.parametrize("cell, reach", [(0.1, 0.03), (0.1, 0.1), (0.05, 0.12)])
def test_lists_in_reach_hold_every_face_within_reach_and_little_else(ti_f64, cell, reach):
    """bin_faces_in_reach: every face within ``reach`` of a point is in the list of the point's
    (clamped) cell, for points in the grid and outside it (brute force over all faces); no listed face
    is farther from its cell's centre than the corners of the cell grown by reach + pad; with reach below
    the cell the lists are shorter than the 27 cells'; the device query over them finds what the brute
    force finds. A reach larger than the cell is allowed now."""
    rng = np.random.default_rng(7)
    v, f = triangle_soup(rng, 300, -0.2, 1.2)
    prepared = prepare_mesh(v, f)
    tri = prepared["tri"]
    n = int(round(1.0 / cell))
    lo, dims, pad = (0.0, 0.0, 0.0), (n, n, n), 0.01 * cell
    start, ids = bin_faces_in_reach(prepared, lo, cell, dims, reach, pad)
    assert start[0] == 0 and start[-1] == len(ids) and np.all(np.diff(start) >= 0)
    pts = np.concatenate([rng.uniform(-0.3, 1.3, (600, 3)), rng.uniform(0.0, 1.0, (600, 3))])
    for p in pts:
        q, _ = closest_point_on_triangle_np(p, tri[:, 0], tri[:, 1], tri[:, 2])
        near = set(np.flatnonzero(np.linalg.norm(q - p, axis=1) <= reach).tolist())
        c = np.clip(np.floor((p - np.asarray(lo)) / cell).astype(int), 0, n - 1)
        ci = (c[0] * n + c[1]) * n + c[2]
        listed = ids[start[ci]:start[ci + 1]]
        assert near <= set(listed.tolist()), (p, sorted(near - set(listed.tolist())))
        assert np.all(np.diff(listed) > 0)
        if np.all((c > 0) & (c < n - 1)):          # an inner cell: nothing far from it is listed
            centre = np.asarray(lo) + (c + 0.5) * cell
            qc, _ = closest_point_on_triangle_np(centre, tri[listed, 0], tri[listed, 1], tri[listed, 2])
            # the test box is the cell grown by reach + pad: its corners are the farthest a listed face gets
            assert np.all(np.linalg.norm(qc - centre, axis=1) <= 0.5 * np.sqrt(3) * (cell + 2 * (reach + pad)) + 1e-12)
    if reach < cell:
        _, nb = bin_face_neighbourhoods(prepared, lo, cell, dims, pad)
        assert len(ids) < 0.8 * len(nb)
    wall = MeshWall(prepared, lo, cell, dims, max_radius=reach)
    out = wall.query(pts, reach)
    for i in range(0, len(pts), 3):
        ref = mesh_contacts_np(pts[i], reach, prepared)
        assert out["count"][i] == len(ref["fid"])
        if len(ref["fid"]) <= K:
            np.testing.assert_array_equal(out["fid"][i, :len(ref["fid"])], ref["fid"])
            np.testing.assert_allclose(out["gap"][i, :len(ref["fid"])], ref["gap"], atol=TOL64, rtol=0)
    with pytest.raises(ValueError, match="max_radius"):
        wall.query(pts[:1], 1.01 * reach)
