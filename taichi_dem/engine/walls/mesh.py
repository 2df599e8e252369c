"""Triangle-mesh walls, device side: the closest point of a triangle and the contacts of a sphere with a
binned triangle mesh (for the canister of thesis ch. 5).

The host side (loading, checks, the prepared arrays, the bins, the NumPy reference) is
:mod:`.mesh_prep`, whose docstring states the conventions: normals by the right-hand rule on
(v0, v1, v2), pointing to the particles' side; feature ids face t -> t, edge e -> T + e, vertex
k -> T + E + k; and the contact rule (a feature is a contact when it is a local minimum of the
distance from the centre: a face interior always, an edge when every face at it has its closest point
on it, a vertex when every face at it has its closest point there; each reported once).

:class:`MeshWall` holds the mesh as Taichi fields; ``contacts(p, radius)`` returns at most
:data:`K` contacts and the uncapped count, so that a caller sees an overflow (the largest count above
K is also kept in the field ``overflow``).
"""
import numpy as np
import taichi as ti

from .mesh_prep import bin_faces_in_reach, default_merge_tol

K = 4                       # contacts per sphere returned by MeshWall.contacts
REGION_FACE, REGION_AB, REGION_BC, REGION_CA, REGION_A, REGION_B, REGION_C = range(7)
_NO_FID = 2147483647        # empty slot while sorting (-1 once returned)

__all__ = ["K", "MeshWall", "closest_point_on_triangle", "REGION_FACE", "REGION_AB", "REGION_BC", "REGION_CA",
           "REGION_A", "REGION_B", "REGION_C"]


@ti.func
def closest_point_on_triangle(p, a, b, c):
    """Closest point q of triangle (a, b, c) to p, and its region: 0 face interior, 1/2/3 edge ab/bc/ca,
    4/5/6 vertex a/b/c (Ericson, Real-Time Collision Detection §5.1.5: Voronoi regions by the signs of
    dot products, tested vertex a, vertex b, edge ab, vertex c, edge ca, edge bc, face). The triangle
    must not be degenerate (:func:`~.mesh_prep.check_triangles`)."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = ab.dot(ap)
    d2 = ac.dot(ap)
    q = a
    region = REGION_A
    if d1 <= 0 and d2 <= 0:
        q = a
        region = REGION_A
    else:
        bp = p - b
        d3 = ab.dot(bp)
        d4 = ac.dot(bp)
        if d3 >= 0 and d4 <= d3:
            q = b
            region = REGION_B
        else:
            vc = d1 * d4 - d3 * d2
            if vc <= 0 and d1 >= 0 and d3 <= 0:
                q = a + (d1 / (d1 - d3)) * ab
                region = REGION_AB
            else:
                cp = p - c
                d5 = ab.dot(cp)
                d6 = ac.dot(cp)
                if d6 >= 0 and d5 <= d6:
                    q = c
                    region = REGION_C
                else:
                    vb = d5 * d2 - d1 * d6
                    if vb <= 0 and d2 >= 0 and d6 <= 0:
                        q = a + (d2 / (d2 - d6)) * ac
                        region = REGION_CA
                    else:
                        va = d3 * d6 - d5 * d4
                        if va <= 0 and d4 - d3 >= 0 and d5 - d6 >= 0:
                            q = b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b)
                            region = REGION_BC
                        else:
                            den = 1.0 / (va + vb + vc)
                            q = a + (vb * den) * ab + (vc * den) * ac
                            region = REGION_FACE
    return q, region


@ti.data_oriented
class MeshWall:
    """A triangle mesh as Taichi fields, binned into a uniform grid, and the contact query of a sphere.

    prepared: :func:`~.mesh_prep.prepare_mesh`'s dict; lo, cell, dims: the grid (origin, cubic cell side
    (m), (nx, ny, nz)); max_radius: the largest sphere radius that will be asked about (each cell's list
    holds every face within that radius of the cell); real: ti.f32 / ti.f64
    (default: Taichi's default float); pad (m): faces' boxes are grown by it when binned (default
    cell / 100, so that rounding the centre's cell never loses a face); merge_tol (m): two contact points
    closer than this are one contact (default 64 rounding units of the coordinates).

    Fields: ``face_a``, ``face_b``, ``face_c`` (vertex positions), ``face_normal`` (unit, particle side),
    ``face_edges`` (edge ids of ab, bc, ca), ``face_verts``, ``edge_verts``, ``edge_faces`` (-1:
    boundary), ``vertex_face_start`` / ``vertex_faces`` (CSR), ``nb_start`` / ``nb_faces`` (CSR, cell index
    (ix ny + iy) nz + iz: the faces that may lie within max_radius of a point of the cell, ascending,
    :func:`~.mesh_prep.bin_faces_in_reach`), ``overflow`` (i32 scalar: the largest uncapped contact
    count above K seen, 0 if none; :meth:`reset_overflow`).
    Host attributes: n_faces, n_edges, n_vertices, dims, lo, cell, pad, merge_tol, max_radius,
    max_faces_per_cell (the longest list), n_bin_entries (entries of all lists).
    """

    K = K

    def __init__(self, prepared: dict, lo, cell: float, dims, max_radius: float, real=None, pad=None,
                 merge_tol=None):
        if real is None:
            real = ti.lang.impl.get_runtime().default_fp
        self.real = real
        cell = float(cell)
        if not (0 < max_radius < float("inf") and cell > 0):
            raise ValueError(f"max_radius {max_radius} and cell {cell} must be positive and finite")
        self.cell = cell
        self.max_radius = float(max_radius)
        self.pad = 0.01 * cell if pad is None else float(pad)
        self.dims = tuple(int(d) for d in dims)
        self.lo = tuple(float(x) for x in lo)
        self.inv_cell = 1.0 / cell
        nb_start, face_ids = bin_faces_in_reach(prepared, lo, cell, self.dims, self.max_radius, self.pad)
        counts = np.diff(nb_start)
        self.max_faces_per_cell = int(counts.max())
        self.n_bin_entries = int(len(face_ids))
        T, E, V = prepared["n_faces"], prepared["n_edges"], prepared["n_vertices"]
        self.n_faces, self.n_edges, self.n_vertices = T, E, V
        eps = float(np.finfo(np.float32 if real == ti.f32 else np.float64).eps)
        self.eps = eps
        self.merge_tol = default_merge_tol(prepared, eps, cell) if merge_tol is None else float(merge_tol)
        npr = np.float32 if real == ti.f32 else np.float64
        tri = prepared["tri"].astype(npr)

        self.face_a = ti.Vector.field(3, real, shape=T)
        self.face_b = ti.Vector.field(3, real, shape=T)
        self.face_c = ti.Vector.field(3, real, shape=T)
        self.face_normal = ti.Vector.field(3, real, shape=T)
        self.face_edges = ti.Vector.field(3, ti.i32, shape=T)
        self.face_verts = ti.Vector.field(3, ti.i32, shape=T)
        self.edge_verts = ti.Vector.field(2, ti.i32, shape=E)
        self.edge_faces = ti.Vector.field(2, ti.i32, shape=E)
        self.vertex_face_start = ti.field(ti.i32, shape=V + 1)
        self.vertex_faces = ti.field(ti.i32, shape=len(prepared["vertex_faces"]))
        self.nb_start = ti.field(ti.i32, shape=len(nb_start))
        self.nb_faces = ti.field(ti.i32, shape=max(1, len(face_ids)))
        self.overflow = ti.field(ti.i32, shape=())

        self.face_a.from_numpy(np.ascontiguousarray(tri[:, 0]))
        self.face_b.from_numpy(np.ascontiguousarray(tri[:, 1]))
        self.face_c.from_numpy(np.ascontiguousarray(tri[:, 2]))
        self.face_normal.from_numpy(prepared["normal"].astype(npr))
        i4 = np.int32
        self.face_edges.from_numpy(prepared["face_edges"].astype(i4))
        self.face_verts.from_numpy(prepared["face_verts"].astype(i4))
        self.edge_verts.from_numpy(prepared["edge_verts"].astype(i4))
        self.edge_faces.from_numpy(prepared["edge_faces"].astype(i4))
        self.vertex_face_start.from_numpy(prepared["vertex_face_start"].astype(i4))
        self.vertex_faces.from_numpy(prepared["vertex_faces"].astype(i4))
        self.nb_start.from_numpy(nb_start.astype(i4))
        if len(face_ids):
            self.nb_faces.from_numpy(face_ids.astype(i4))
        self.overflow[None] = 0

    # ------------------------------------------------------------------------------- host helpers

    def overflow_count(self) -> int:
        """The largest uncapped contact count above K seen since the last reset (0: never)."""
        return int(self.overflow[None])

    def reset_overflow(self):
        self.overflow[None] = 0

    def query(self, points, radius):
        """Contacts of spheres at ``points`` (N, 3) with radius ``radius`` (scalar or (N,)), for tests and
        scenes: dict of ``count`` (N,) (uncapped), ``gap`` (N, K), ``normal`` (N, K, 3), ``point``
        (N, K, 3), ``fid`` (N, K) (-1 in unused slots)."""
        npr = np.float32 if self.real == ti.f32 else np.float64
        pts = np.ascontiguousarray(np.asarray(points, dtype=npr).reshape(-1, 3))
        n = len(pts)
        rad = np.ascontiguousarray(np.broadcast_to(np.asarray(radius, dtype=npr), (n,)))
        if n and float(rad.max()) > self.max_radius * (1 + 1e-6):
            raise ValueError(f"radius {float(rad.max())} is above the mesh's max_radius {self.max_radius}: its "
                             "lists would miss faces")
        out = dict(count=np.zeros(n, np.int32), gap=np.zeros((n, K), npr), normal=np.zeros((n, K, 3), npr),
                   point=np.zeros((n, K, 3), npr), fid=np.zeros((n, K), np.int32))
        if n:
            self._query(pts, rad, out["count"], out["gap"], out["normal"], out["point"], out["fid"])
        return out

    @ti.kernel
    def _query(self, pts: ti.types.ndarray(), rad: ti.types.ndarray(), count: ti.types.ndarray(),
               gap: ti.types.ndarray(), normal: ti.types.ndarray(), point: ti.types.ndarray(),
               fid: ti.types.ndarray()):
        for i in range(pts.shape[0]):
            p = ti.Vector([pts[i, 0], pts[i, 1], pts[i, 2]], dt=self.real)
            n, g, nm, pt, f = self.contacts(p, ti.cast(rad[i], self.real))
            count[i] = n
            for j in ti.static(range(K)):
                gap[i, j] = g[j]
                fid[i, j] = f[j]
                for k in ti.static(range(3)):
                    normal[i, j, k] = nm[j, k]
                    point[i, j, k] = pt[j, k]

    # ------------------------------------------------------------------------------- device

    @ti.func
    def cell_coord(self, x):
        """Cell (ix, iy, iz) of a point, clamped into the grid (as the faces are when binned)."""
        c = ti.Vector([0, 0, 0])
        for k in ti.static(range(3)):
            u = ti.min(ti.max((x[k] - self.lo[k]) * self.inv_cell, -1.0), ti.static(float(self.dims[k])))
            c[k] = ti.min(ti.max(ti.floor(u, ti.i32), 0), self.dims[k] - 1)
        return c

    @ti.func
    def closest_on_face(self, p, t):
        return closest_point_on_triangle(p, self.face_a[t], self.face_b[t], self.face_c[t])

    @ti.func
    def feature_id(self, t, region):
        """Feature id of region ``region`` of face t: t, T + edge or T + E + vertex."""
        fid = t
        if region >= REGION_A:
            fid = ti.static(self.n_faces + self.n_edges) + self.face_verts[t][region - REGION_A]
        elif region >= REGION_AB:
            fid = ti.static(self.n_faces) + self.face_edges[t][region - REGION_AB]
        return fid

    @ti.func
    def is_local_min(self, p, t, region):
        """Whether face t's closest feature (region) is a contact that t reports: a face interior always;
        an edge when t is its first face and every face at it has its closest point to p on it; a vertex
        when t is its first face and every face at it has its closest point to p there."""
        keep = 1
        if region >= REGION_A:
            k = self.face_verts[t][region - REGION_A]
            s0 = self.vertex_face_start[k]
            s1 = self.vertex_face_start[k + 1]
            if self.vertex_faces[s0] != t:
                keep = 0
            else:
                for s in range(s0 + 1, s1):
                    f = self.vertex_faces[s]
                    _, r2 = self.closest_on_face(p, f)
                    if r2 < REGION_A:
                        keep = 0
                    elif self.face_verts[f][r2 - REGION_A] != k:
                        keep = 0
                    if keep == 0:
                        break
        elif region >= REGION_AB:
            e = self.face_edges[t][region - REGION_AB]
            ef = self.edge_faces[e]
            if ef[0] != t:
                keep = 0
            elif ef[1] >= 0:
                _, r2 = self.closest_on_face(p, ef[1])
                if r2 < REGION_AB or r2 > REGION_CA:
                    keep = 0
                elif self.face_edges[ef[1]][r2 - REGION_AB] != e:
                    keep = 0
        return keep

    @ti.func
    def contact_geometry(self, p, q, t, region, radius):
        """Gap and normal of a contact at q reported by face t: a face contact has the face normal and
        gap (p - q) . n (negative behind the face); an edge or vertex contact |p - q| and (p - q) / |p - q|,
        except that the normal of face t (or of the edge's other face) is taken when p - q is parallel to
        it within rounding (|(p - q) x n| <= merge_tol: p is over the face to the precision of the
        coordinates, and the direction of a short p - q would carry that rounding divided by |p - q|),
        and face t's normal when p lies on the feature."""
        d = p - q
        nt = self.face_normal[t]
        gap = d.dot(nt)
        nrm = nt
        if region != REGION_FACE:
            dist = d.norm()
            gap = dist
            if dist > ti.static(self.eps) * radius:
                nrm = d / dist
            tol2 = ti.static(self.merge_tol * self.merge_tol)
            if d.cross(nt).norm_sqr() <= tol2:
                nrm = nt
                gap = d.dot(nt)
            elif region <= REGION_CA:
                ef = self.edge_faces[self.face_edges[t][region - REGION_AB]]
                t2 = ef[0] + ef[1] - t
                if ef[1] >= 0:
                    n2 = self.face_normal[t2]
                    if d.cross(n2).norm_sqr() <= tol2:
                        nrm = n2
                        gap = d.dot(n2)
        return gap, nrm

    @ti.func
    def contacts(self, p, radius):
        """Contacts of the sphere (centre p, radius) with the mesh: (count, gaps, normals, points, fids).

        count: the number of contacts, NOT capped at K (count > K: only the K deepest are returned,
        and ``overflow`` records it); gaps ti.Vector(K): distance from p to the contact point (m; the
        contact overlaps by radius - gap); normals ti.Matrix(K, 3): unit, from the wall to the particle;
        points ti.Matrix(K, 3): the contact points on the surface; fids ti.Vector(K, i32): feature ids
        (-1 in unused slots). Slots 0..min(count, K) - 1 are filled, in ascending feature id.
        Visits the faces of p's cell's one precomputed list (every face within ``max_radius`` of the
        cell: ``radius`` must not exceed it), keeps the features within ``radius`` (gap <= radius) that
        are local minima of the distance (module docstring)."""
        gaps = ti.Vector.zero(self.real, K)
        normals = ti.Matrix.zero(self.real, K, 3)
        points = ti.Matrix.zero(self.real, K, 3)
        fids = ti.Vector.zero(ti.i32, K)
        for j in ti.static(range(K)):
            fids[j] = _NO_FID
        count = 0
        nbuf = 0
        r2 = radius * radius
        tol2 = ti.static(self.merge_tol * self.merge_tol)
        best_d2 = r2
        best_t = -1
        best_region = 0
        best_q = p
        c = self.cell_coord(p)
        ci = (c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2]
        for s in range(self.nb_start[ci], self.nb_start[ci + 1]):
            t = self.nb_faces[s]
            q, region = self.closest_on_face(p, t)
            d2 = (p - q).norm_sqr()
            if d2 <= r2:
                if d2 <= best_d2:
                    best_d2 = d2
                    best_t = t
                    best_region = region
                    best_q = q
                if self.is_local_min(p, t, region):
                    fid = self.feature_id(t, region)
                    gap, nrm = self.contact_geometry(p, q, t, region, radius)
                    # one contact where two coincide (a tie broken both ways in rounding)
                    merged = 0
                    for j in range(nbuf):
                        dq2 = 0.0
                        for k in ti.static(range(3)):
                            dq2 += (points[j, k] - q[k]) ** 2
                        if dq2 <= tol2:
                            merged = 1
                            if fid < fids[j]:
                                fids[j] = fid
                                gaps[j] = gap
                                for k in ti.static(range(3)):
                                    normals[j, k] = nrm[k]
                                    points[j, k] = q[k]
                    if merged == 0:
                        count += 1
                        slot = nbuf
                        if nbuf < K:
                            nbuf += 1
                        else:       # full: replace the shallowest if this one is deeper
                            slot = 0
                            for j in ti.static(range(1, K)):
                                if gaps[j] > gaps[slot]:
                                    slot = j
                            if gap >= gaps[slot]:
                                slot = -1
                        if slot >= 0:
                            fids[slot] = fid
                            gaps[slot] = gap
                            for k in ti.static(range(3)):
                                normals[slot, k] = nrm[k]
                                points[slot, k] = q[k]
        if count == 0 and best_t >= 0:
            # rounding left no local minimum although a face is within reach: the nearest feature
            gap, nrm = self.contact_geometry(p, best_q, best_t, best_region, radius)
            count = 1
            fids[0] = self.feature_id(best_t, best_region)
            gaps[0] = gap
            for k in ti.static(range(3)):
                normals[0, k] = nrm[k]
                points[0, k] = best_q[k]
        if count > K:
            ti.atomic_max(self.overflow[None], count)
        # ascending feature id (empty slots last), whatever order the cells were visited in
        for i in ti.static(range(K - 1)):
            for j in ti.static(range(K - 1 - i)):
                if fids[j] > fids[j + 1]:
                    fids[j], fids[j + 1] = fids[j + 1], fids[j]
                    gaps[j], gaps[j + 1] = gaps[j + 1], gaps[j]
                    for k in ti.static(range(3)):
                        normals[j, k], normals[j + 1, k] = normals[j + 1, k], normals[j, k]
                        points[j, k], points[j + 1, k] = points[j + 1, k], points[j, k]
        for j in ti.static(range(K)):
            if fids[j] == _NO_FID:
                fids[j] = -1
        return count, gaps, normals, points, fids
