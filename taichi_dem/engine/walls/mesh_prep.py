"""Triangle-mesh walls, host side (NumPy and trimesh): load an STL, check it, prepare its arrays, bin its
faces into a uniform grid, and a brute-force NumPy reference of the contact rule.

The device side (Taichi fields and the ``ti.func`` contact query) is :mod:`.mesh`.

Conventions
-----------
* Winding: the unit normal of face (v0, v1, v2) is ``(v1 - v0) x (v2 - v0) / |...|`` (right-hand rule),
  and it points to the side where the particles live. An STL of a closed solid has outward normals, so a
  container given as the solid of its inside has to be flipped (:func:`flip_faces`); :func:`signed_volume`
  tells which way a closed mesh is wound (> 0: normals point out of the enclosed volume).
* Feature ids: face t -> t, edge e -> T + e, vertex k -> T + E + k (T faces, E edges). So a lower id
  means face before edge before vertex.
* Regions of :func:`closest_point_on_triangle_np` (and of the device function): 0 face interior,
  1/2/3 edge ab/bc/ca, 4/5/6 vertex a/b/c. Edge slot j of a face (``face_edges[t, j]``) is region
  j + 1, vertex slot j (``face_verts[t, j]``) is region j + 4.

Contact rule ("local minimum"; both :func:`mesh_contacts_np` and ``MeshWall.contacts``)
-----------------------------------------------------------------------------------------
A sphere's contacts with the mesh are the local minima of the distance from its centre p to the
surface that lie within its radius:

* a face contact (p projects into the face's interior) is always kept;
* an edge contact is kept only if *every* face at that edge (one or two) has its closest point to p on
  that same edge; it is reported once (feature id, not per face);
* a vertex contact is kept only if every face at that vertex has its closest point at that vertex;
  reported once.

This implies the simpler rule "an edge is dropped if an adjacent face gives a face contact, a vertex
if an adjacent face or edge gives a contact", and it also drops the edges and vertices of faces
further away that the simpler rule keeps once a sphere's contact patch spans more than one triangle
(rule ``"adjacent"`` of :func:`mesh_contacts_np`, kept to show that). Two kept contacts whose points
coincide within ``merge_tol`` (a tie broken differently by the two faces at an edge, in rounding) are
one contact (the lower feature id stays). If rounding leaves no contact although some face is within
the radius, the nearest feature is the contact (the global minimum is always a local one).

Gap and normal: a face contact has normal = the face normal and gap = (p - q) . n, which are
(p - q) / |p - q| and |p - q| on the particle side (to rounding); a centre *behind* the face gets
gap < 0 with the face normal, so that it is pushed back to the particle side. An edge or vertex
contact has gap = |p - q| and normal = (p - q) / |p - q|, except where p - q is parallel to the normal
n of the reporting face (or of the edge's other face) within rounding, |(p - q) x n| <= merge_tol:
then p is over that face to the precision of the coordinates and the contact takes n and
gap = (p - q) . n (the direction of a short p - q would carry the rounding of the coordinates divided
by |p - q|); on the feature itself (p = q) the reporting face's normal. The caller compares gap
with its radius (overlap = radius - gap).
"""
from __future__ import annotations

import os

import numpy as np

__all__ = ["MeshError", "load_stl", "merge_vertices", "check_triangles", "check_closed", "signed_volume",
           "flip_faces", "prepare_mesh", "feature_kind", "face_cell_ranges", "bin_faces",
           "bin_faces_in_reach", "default_merge_tol",
           "AREA_RTOL"]

# a triangle is degenerate when twice its area is below AREA_RTOL x (its longest edge)^2, i.e. when its
# smallest angle is below ~1e-8 rad (a needle or a collapsed triangle: no normal, no closest point)
AREA_RTOL = 1e-8


class MeshError(ValueError):
    """A mesh that cannot be used as a wall; the message is one line."""

    def __init__(self, msg: str):
        super().__init__(" ".join(str(msg).split()))


# ---------------------------------------------------------------------------------------- loading

def load_stl(path, merge_tol: float = 0.0, area_rtol: float = AREA_RTOL):
    """Vertices ``(V, 3)`` float64 and faces ``(T, 3)`` int64 of a binary or ASCII STL file.

    Duplicate vertices (an STL repeats each vertex for every triangle) are merged: exactly equal
    coordinates by default, or those equal after rounding to a grid of ``merge_tol`` (m) when > 0.
    Vertices keep the order of their first appearance. Raises :class:`MeshError` for a missing or
    unreadable file, a file without triangles, non-finite coordinates and degenerate triangles.
    Closure is not checked here (:func:`check_closed`).
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise MeshError(f"{path}: no such file")
    size = os.path.getsize(path)
    if size == 0:
        raise MeshError(f"{path}: empty file, no triangles")
    try:
        import trimesh
        mesh = trimesh.load(path, file_type="stl", force="mesh", process=False)
    except Exception as e:  # trimesh raises many kinds; all mean "not a readable STL"
        raise MeshError(f"{path}: not a readable STL file ({type(e).__name__}: {e})") from e
    v = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3)
    f = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    if len(f) == 0:
        raise MeshError(f"{path}: no triangles (an empty mesh, or not an STL file: {size} bytes)")
    if not np.all(np.isfinite(v)):
        raise MeshError(f"{path}: {int(np.sum(~np.isfinite(v).all(axis=1)))} vertices with non-finite coordinates")
    v, f = merge_vertices(v, f, merge_tol)
    check_triangles(v, f, name=path, area_rtol=area_rtol)
    return v, f


def merge_vertices(vertices, faces, tol: float = 0.0):
    """Merge vertices with equal coordinates (or equal after rounding to multiples of ``tol`` when
    ``tol > 0``); returns (vertices, faces) with the vertices in order of first use."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    key = np.round(v / tol) if tol > 0 else v
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    order = np.argsort(first, kind="stable")          # unique rows in order of first appearance
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return v[first[order]].copy(), rank[inverse][f]


def check_triangles(vertices, faces, name: str = "mesh", area_rtol: float = AREA_RTOL):
    """Raise :class:`MeshError` for out-of-range vertex ids or degenerate (zero-area) triangles."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise MeshError(f"{name}: no triangles (faces must be a non-empty (T, 3) array, got {f.shape})")
    if f.min() < 0 or f.max() >= len(v):
        raise MeshError(f"{name}: face vertex ids outside 0..{len(v) - 1}")
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    lmax2 = np.max([np.sum((b - a) ** 2, 1), np.sum((c - b) ** 2, 1), np.sum((a - c) ** 2, 1)], axis=0)
    bad = np.flatnonzero(~(area2 > area_rtol * lmax2) | (lmax2 == 0))
    if len(bad):
        t = int(bad[0])
        raise MeshError(f"{name}: {len(bad)} degenerate (zero-area) triangles, the first is #{t} with vertices "
                        f"{np.array2string(v[f[t]], precision=6, separator=',').replace(chr(10), '')}")


def _edge_table(faces):
    """Sorted edge keys, per (face, slot) the edge id, and the multiplicity of each edge."""
    f = np.asarray(faces, dtype=np.int64)
    start = f.reshape(-1)                            # slot j of face t: edge (f[t, j], f[t, (j + 1) % 3])
    end = f[:, [1, 2, 0]].reshape(-1)
    key = np.stack([np.minimum(start, end), np.maximum(start, end)], axis=1)
    edges, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return edges, inverse.ravel().reshape(-1, 3), counts, start < end


def check_closed(vertices, faces, name: str = "mesh"):
    """Raise :class:`MeshError` unless the mesh is watertight: every edge shared by exactly two faces
    (trimesh's ``is_watertight``, and the boundary / non-manifold edges counted for the message)."""
    import trimesh
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    edges, _, counts, _ = _edge_table(f)
    boundary = np.flatnonzero(counts == 1)
    over = np.flatnonzero(counts > 2)
    tm_closed = trimesh.Trimesh(vertices=v, faces=f, process=False).is_watertight
    if len(boundary) or len(over) or not tm_closed:
        parts = []
        if len(boundary):
            i, j = edges[boundary[0]]
            parts.append(f"{len(boundary)} boundary edges (the first from vertex {i} at {tuple(np.round(v[i], 6))} "
                         f"to vertex {j} at {tuple(np.round(v[j], 6))})")
        if len(over):
            parts.append(f"{len(over)} edges shared by more than two faces")
        if not parts:
            parts.append("trimesh finds it not watertight")
        raise MeshError(f"{name}: mesh is not closed: " + "; ".join(parts))


def signed_volume(vertices, faces) -> float:
    """Volume enclosed by a closed mesh, > 0 when its normals point outward (out of the volume)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.sum(a * np.cross(b, c)) / 6.0)


def flip_faces(faces):
    """The same triangles wound the other way (normals reversed)."""
    return np.asarray(faces)[:, [0, 2, 1]].copy()


# ---------------------------------------------------------------------------------------- prepare

def prepare_mesh(vertices, faces, name: str = "mesh", area_rtol: float = AREA_RTOL) -> dict:
    """The arrays of a mesh wall (NumPy). Raises :class:`MeshError` for degenerate triangles, edges
    shared by more than two faces and a winding that flips between two faces sharing an edge (their
    normals would point to different sides).

    Keys (T faces, E edges, V vertices):

    ``vertices`` (V, 3) f8; ``face_verts`` (T, 3) i4 (v0, v1, v2); ``tri`` (T, 3, 3) f8 (the three vertex
    positions of each face); ``normal`` (T, 3) f8 (unit, right-hand rule on (v0, v1, v2): the particle
    side); ``face_edges`` (T, 3) i4 (edge ids of ab = v0v1, bc = v1v2, ca = v2v0); ``edge_verts`` (E, 2) i4
    (lower id first); ``edge_faces`` (E, 2) i4 (the lower face id first, -1 for a boundary edge);
    ``vertex_face_start`` (V + 1,) i4 and ``vertex_faces`` (3T,) i4 (CSR: the faces at each vertex,
    ascending); ``n_faces``, ``n_edges``, ``n_vertices`` (ints). Feature ids: face t -> t, edge e -> T + e,
    vertex k -> T + E + k.
    """
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    check_triangles(v, f, name=name, area_rtol=area_rtol)
    T, V = len(f), len(v)
    if 3 * T + V >= 2 ** 31 - 1:
        raise MeshError(f"{name}: {T} faces is too many for 32-bit ids")
    edges, face_edges, counts, forward = _edge_table(f)
    E = len(edges)
    if np.any(counts > 2):
        e = int(np.flatnonzero(counts > 2)[0])
        raise MeshError(f"{name}: {int(np.sum(counts > 2))} edges shared by more than two faces (non-manifold), "
                        f"the first between vertices {edges[e][0]} and {edges[e][1]}")
    # per edge its faces, lower face id first (slots are listed face by face)
    slot_face = np.repeat(np.arange(T), 3)
    slot_edge = face_edges.reshape(-1)
    order = np.argsort(slot_edge, kind="stable")
    first = np.zeros(E + 1, dtype=np.int64)
    np.cumsum(counts, out=first[1:])
    edge_faces = np.full((E, 2), -1, dtype=np.int64)
    edge_faces[:, 0] = slot_face[order[first[:-1]]]
    two = np.flatnonzero(counts == 2)
    edge_faces[two, 1] = slot_face[order[first[two] + 1]]
    # consistent winding: the two faces of an interior edge run along it in opposite directions
    fwd = forward.reshape(-1)[order]
    bad = two[fwd[first[two]] == fwd[first[two] + 1]]
    if len(bad):
        e = int(bad[0])
        raise MeshError(f"{name}: inconsistent winding at {len(bad)} edges (faces {edge_faces[e, 0]} and "
                        f"{edge_faces[e, 1]} run the same way along the edge of vertices {edges[e][0]}, "
                        f"{edges[e][1]}): normals must all point to the particle side")
    # per vertex its faces (CSR, ascending face ids)
    fv = f.reshape(-1)
    vorder = np.argsort(fv, kind="stable")
    vcount = np.bincount(fv, minlength=V)
    vstart = np.zeros(V + 1, dtype=np.int64)
    np.cumsum(vcount, out=vstart[1:])
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1)[:, None]
    i4 = np.int32
    return dict(vertices=v, face_verts=f.astype(i4), tri=tri, normal=n, face_edges=face_edges.astype(i4),
                edge_verts=edges.astype(i4), edge_faces=edge_faces.astype(i4),
                vertex_face_start=vstart.astype(i4), vertex_faces=slot_face[vorder].astype(i4),
                n_faces=T, n_edges=E, n_vertices=V)


def feature_kind(fid: int, prepared: dict):
    """('face', t), ('edge', e) or ('vertex', k) of a feature id."""
    T, E = prepared["n_faces"], prepared["n_edges"]
    fid = int(fid)
    if fid < 0:
        raise ValueError(f"feature id {fid} < 0")
    if fid < T:
        return "face", fid
    if fid < T + E:
        return "edge", fid - T
    if fid < T + E + prepared["n_vertices"]:
        return "vertex", fid - T - E
    raise ValueError(f"feature id {fid} beyond the mesh's {T + E + prepared['n_vertices']} features")


# ---------------------------------------------------------------------------------------- binning

def face_cell_ranges(prepared: dict, lo, cell: float, dims, pad: float = 0.0):
    """Per face the first and last cell (ix, iy, iz) its bounding box, grown by ``pad`` (m), overlaps,
    clamped into the grid (a face outside goes to the border cells): two (T, 3) int arrays."""
    lo = np.asarray(lo, dtype=np.float64).reshape(3)
    dims = np.asarray(dims, dtype=np.int64).reshape(3)
    if cell <= 0 or np.any(dims < 1):
        raise ValueError(f"cell size {cell} and dims {tuple(dims)} must be positive")
    tri = prepared["tri"]
    bmin = tri.min(axis=1) - pad
    bmax = tri.max(axis=1) + pad
    cmin = np.clip(np.floor((bmin - lo) / cell), 0, dims - 1).astype(np.int64)
    cmax = np.clip(np.floor((bmax - lo) / cell), 0, dims - 1).astype(np.int64)
    return cmin, cmax


def _cells_of_boxes(lo, hi, max_entries: int, what: str):
    """Every (box, cell) of the integer boxes [lo, hi] (T, 3) inclusive: (box index (M,), cell (M, 3)),
    boxes in order, each box's cells with iz fastest. MeshError past ``max_entries``."""
    ext = hi - lo + 1
    size = np.prod(ext, axis=1)
    total = int(size.sum())
    if total > max_entries:
        raise MeshError(f"binning the mesh gives {total} {what} for its triangles")
    face = np.repeat(np.arange(len(size), dtype=np.int64), size)
    start = np.zeros(len(size) + 1, dtype=np.int64)
    np.cumsum(size, out=start[1:])
    off = np.arange(total, dtype=np.int64) - start[face]
    eyz = ext[face, 1] * ext[face, 2]
    c = np.stack([lo[face, 0] + off // eyz, lo[face, 1] + (off // ext[face, 2]) % ext[face, 1],
                  lo[face, 2] + off % ext[face, 2]], axis=1)
    return face, c


def bin_faces(prepared: dict, lo, cell: float, dims, pad: float = 0.0, max_entries: int = 50_000_000):
    """CSR lists of the faces overlapping each cell of a uniform grid (origin ``lo``, cubic cells of side
    ``cell``, ``dims`` = (nx, ny, nz); cell (ix, iy, iz) has index (ix ny + iy) nz + iz, as
    :class:`~taichi_dem.engine.cells.CellGrid`): ``cell_start`` (C + 1,) and ``face_ids``, the faces of cell
    c being ``face_ids[cell_start[c]:cell_start[c + 1]]``, ascending. A face is listed in every cell its
    bounding box grown by ``pad`` overlaps (conservative); one outside the grid is clamped into the
    border cells. Cost: one entry per (face, overlapped cell), a counting sort over them."""
    dims = tuple(int(d) for d in dims)
    cmin, cmax = face_cell_ranges(prepared, lo, cell, dims, pad)
    face, c = _cells_of_boxes(cmin, cmax, max_entries, f"(face, cell) entries: cells of {cell} m are too small")
    ncell = dims[0] * dims[1] * dims[2]
    cid = (c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2]
    counts = np.bincount(cid, minlength=ncell)
    cell_start = np.zeros(ncell + 1, dtype=np.int64)
    np.cumsum(counts, out=cell_start[1:])
    order = np.argsort(cid, kind="stable")             # faces stay ascending within a cell
    return cell_start.astype(np.int32), face[order].astype(np.int32)


def default_merge_tol(prepared: dict, eps: float, length: float) -> float:
    """Distance (m) below which two contact points are one: 64 rounding units of the coordinates."""
    return 64.0 * eps * (float(np.max(np.abs(prepared["vertices"]))) + float(length))


def _triangles_meet_boxes(v, lo, hi):
    """Per row m, whether triangle v[m] (M, 3, 3) meets the box [lo[m], hi[m]] (M, 3): the separating
    axis test (the box's 3 axes, the triangle's normal, the 9 edge-axis cross products)."""
    ctr, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
    v = v - ctr[:, None, :]
    sep = np.any(v.min(axis=1) > h, axis=1) | np.any(v.max(axis=1) < -h, axis=1)
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    sep |= np.abs(np.einsum("ij,ij->i", n, v[:, 0])) > np.sum(h * np.abs(n), axis=1)
    for j in range(3):
        e = v[:, (j + 1) % 3] - v[:, j]
        for axis in np.eye(3):
            a = np.cross(np.broadcast_to(axis, e.shape), e)
            p = np.einsum("mkj,mj->mk", v, a)
            r = np.sum(h * np.abs(a), axis=1)
            sep |= (p.min(axis=1) > r) | (p.max(axis=1) < -r)
    return ~sep


def bin_faces_in_reach(prepared: dict, lo, cell: float, dims, reach: float, pad: float = 0.0,
                       max_entries: int = 50_000_000, chunk: int = 500_000):
    """Per cell c of a grid (as :func:`bin_faces`), the faces that may lie within ``reach`` (m) of a
    point of c: those meeting c's box grown by ``reach + pad`` (a border cell's box reaches out of the
    grid without end, as points outside are clamped into it), by the separating axis test. CSR
    ``(nb_start (C + 1,), nb_faces)``, each list ascending. A sphere of radius <= ``reach`` centred in c
    reads one list that holds every face it can touch, and few more: where the 27 cells around c (the lists
    before these) hold every face within a cell, these hold only the faces near c itself (on the DosG11 canister's mesh,
    12 against 33 on average over the cells that hold any). Cost: one test per (face, cell of its box
    grown by ``reach + pad``)."""
    dims = tuple(int(d) for d in dims)
    dm = np.asarray(dims, dtype=np.int64)
    lo = np.asarray(lo, dtype=np.float64).reshape(3)
    grow = float(reach) + float(pad)
    if not grow >= 0:
        raise ValueError(f"reach {reach} and pad {pad} must be >= 0")
    cmin, cmax = face_cell_ranges(prepared, lo, cell, dims, grow)
    face, c = _cells_of_boxes(cmin, cmax, max_entries, f"(face, cell) entries: cells of {cell} m are too small")
    tri = prepared["tri"]
    far = 1e3 * (float(np.abs(tri).max(initial=0.0)) + float(np.abs(lo).max()) + cell * float(dm.max()))
    keep = np.zeros(len(face), dtype=bool)
    for s in range(0, len(face), chunk):
        f, cc = face[s:s + chunk], c[s:s + chunk]
        blo = np.where(cc == 0, -far, lo + cc * cell - grow)
        bhi = np.where(cc == dm - 1, far, lo + (cc + 1) * cell + grow)
        keep[s:s + chunk] = _triangles_meet_boxes(tri[f], blo, bhi)
    face, c = face[keep], c[keep]
    ncell = dims[0] * dims[1] * dims[2]
    cid = (c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2]
    order = np.lexsort((face, cid))
    counts = np.bincount(cid, minlength=ncell)
    nb_start = np.zeros(ncell + 1, dtype=np.int64)
    np.cumsum(counts, out=nb_start[1:])
    return nb_start.astype(np.int32), face[order].astype(np.int32)
