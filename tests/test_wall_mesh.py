"""Triangle-mesh walls (engine/walls/mesh.py, mesh_prep.py): closest points, the one-contact rule on
tessellated planes, tubes and corners against analytic walls (the grid's lists: test_wall_mesh_bins.py; STL:
test_wall_mesh_stl.py)."""
import numpy as np
import pytest
import taichi as ti

from taichi_dem.engine.walls.mesh import K, MeshWall, closest_point_on_triangle
from taichi_dem.engine.walls.mesh_prep import merge_vertices, prepare_mesh
from taichi_dem.engine.walls.mesh_shapes import closest_point_on_triangle_np, mesh_contacts_np, plane_mesh, tube_mesh

# f64 geometry: coordinates of order 1 carry rounding of ~1e-16; the closest-point arithmetic (a few
# products and one division) loses at most a few orders more, so 1e-12 is tight yet safe.
TOL64 = 1e-12


def grid_for(prepared, cell):
    """A grid with one empty cell layer around the mesh's bounding box."""
    v = prepared["vertices"]
    lo = v.min(axis=0) - cell
    dims = np.ceil((v.max(axis=0) - v.min(axis=0)) / cell).astype(int) + 2
    return lo, cell, tuple(dims)


def rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.diag(r))


@ti.kernel
def _closest_kernel(p: ti.types.ndarray(), tri: ti.types.ndarray(), q: ti.types.ndarray(),
                    region: ti.types.ndarray()):
    for i in range(p.shape[0]):
        pi = ti.Vector([p[i, 0], p[i, 1], p[i, 2]])
        a = ti.Vector([tri[i, 0, 0], tri[i, 0, 1], tri[i, 0, 2]])
        b = ti.Vector([tri[i, 1, 0], tri[i, 1, 1], tri[i, 1, 2]])
        c = ti.Vector([tri[i, 2, 0], tri[i, 2, 1], tri[i, 2, 2]])
        qi, r = closest_point_on_triangle(pi, a, b, c)
        region[i] = r
        for k in ti.static(range(3)):
            q[i, k] = qi[k]


def region_cases(rng, n_each):
    """Random triangles with points placed in each of the 7 Voronoi regions, and free random points."""
    tris, pts = [], []
    for _ in range(n_each):
        a, b, c = rng.normal(size=(3, 3))
        n = np.cross(b - a, c - a)
        n /= np.linalg.norm(n)
        h = rng.normal() * 0.5
        u, v = rng.dirichlet([1, 1, 1])[:2]
        pts.append(a + u * (b - a) + v * (c - a) + h * n)                      # face
        for x, y, z in ((a, b, c), (b, c, a), (c, a, b)):                        # edges xy, away from z
            e = (y - x) / np.linalg.norm(y - x)
            out = np.cross(e, n) if np.cross(e, n) @ (z - x) < 0 else -np.cross(e, n)
            pts.append(x + rng.uniform(0.05, 0.95) * (y - x) + rng.uniform(0.05, 1) * out + h * n)
        for x, y, z in ((a, b, c), (b, c, a), (c, a, b)):                        # vertices
            d = (y - x) / np.linalg.norm(y - x) + (z - x) / np.linalg.norm(z - x)
            pts.append(x - rng.uniform(0.05, 1) * d + h * n)
        tris += [(a, b, c)] * 7
        pts.append(rng.normal(size=3) * 2)                                       # anywhere
        tris.append((a, b, c))
    return np.array(pts), np.array(tris)


def brute_distance(p, tri, n=300):
    """Min distance from p to a barycentric grid of n(n+1)/2 samples of the triangle: never below the
    true distance, above it by at most the grid step (longest edge / n)."""
    i, j = np.triu_indices(n + 1)
    u, v = (j - i) / n, i / n
    w = 1 - u - v
    s = w[:, None] * tri[0] + u[:, None] * tri[1] + v[:, None] * tri[2]
    return np.sqrt(np.min(np.sum((s - p) ** 2, axis=1)))


def test_closest_point_on_triangle_regions(ti_f64):
    rng = np.random.default_rng(1)
    p, tri = region_cases(rng, 40)
    q = np.zeros_like(p)
    region = np.zeros(len(p), np.int32)
    _closest_kernel(p, tri, q, region)
    assert set(region.tolist()) == set(range(7)), "every region is hit"
    q_np, region_np = closest_point_on_triangle_np(p, tri[:, 0], tri[:, 1], tri[:, 2])
    np.testing.assert_array_equal(region, region_np)
    np.testing.assert_allclose(q, q_np, atol=TOL64, rtol=0)
    n_grid = 300
    for i in range(len(p)):
        a, b, c = tri[i]
        d = np.linalg.norm(p[i] - q[i])
        step = max(np.linalg.norm(b - a), np.linalg.norm(c - b), np.linalg.norm(a - c)) / n_grid
        dbf = brute_distance(p[i], tri[i], n_grid)
        assert d <= dbf + TOL64, "the closest point is no farther than any sample"
        assert dbf <= d + step, "and a sample lies within one grid step of it"
        # q lies on the feature that region names
        m = np.array([b - a, c - a]).T
        u, v = np.linalg.lstsq(m, q[i] - a, rcond=None)[0]
        bary = np.array([1 - u - v, u, v])
        assert np.all(bary > -1e-9) and np.linalg.norm(a + m @ [u, v] - q[i]) < 1e-9
        r = region[i]
        zero = {0: [], 1: [2], 2: [0], 3: [1], 4: [1, 2], 5: [0, 2], 6: [0, 1]}[r]
        assert np.all(np.abs(bary[zero]) < 1e-9), (r, bary)
        if r == 0:
            assert np.all(bary > 0)
    # the constructed cases land in the region they were built for (the first 7 of every 8)
    expect = np.tile([0, 1, 2, 3, 4, 5, 6, -1], 40)
    built = expect >= 0
    np.testing.assert_array_equal(region[built], expect[built])


def tilted_plane(rng, n=8, jitter=0.15):
    """A unit square in a random orientation, tessellated irregularly: (prepared, origin, normal)."""
    rot = rotation(rng)
    o = rng.normal(size=3) * 0.3
    v, f = plane_mesh(o, rot[:, 0], rot[:, 1], n, n, jitter=jitter, rng=rng)
    return prepare_mesh(v, f), o, np.cross(rot[:, 0], rot[:, 1]), rot


def plane_probe_points(rng, prepared, o, rot, radius, n_random=300):
    """Points of the plane at least ``radius`` inside its border: random ones, points on shared
    (interior) edges and the shared vertices themselves. Returns (points, is_random)."""
    st = lambda x: (x - o) @ rot[:, :2]
    inside = lambda x: np.all((st(x) > radius) & (st(x) < 1 - radius), axis=-1)
    rnd = o + rng.uniform(radius, 1 - radius, (n_random, 2)) @ rot[:, :2].T
    ev = prepared["vertices"][prepared["edge_verts"][prepared["edge_faces"][:, 1] >= 0]]
    s = rng.uniform(0, 1, (len(ev), 1))
    on_edges = np.concatenate([s * ev[:, 0] + (1 - s) * ev[:, 1], 0.5 * ev[:, 0] + 0.5 * ev[:, 1]])
    verts = prepared["vertices"]
    special = np.concatenate([on_edges, verts])
    special = special[inside(special)]
    return np.concatenate([rnd, special]), np.r_[np.ones(len(rnd), bool), np.zeros(len(special), bool)]


@pytest.mark.parametrize("radius", [0.05, 0.3])
def test_flat_plane_one_contact(ti_f64, radius):
    """A plane cut into irregular triangles is one plane: one contact at the analytic distance with the
    plane's normal, wherever the sphere is (face interior, shared edge, shared vertex). radius 0.3 is
    larger than the triangles (~0.125), so the contact patch spans several of them."""
    rng = np.random.default_rng(2)
    prepared, o, n, rot = tilted_plane(rng)
    ts = np.sum(prepared["normal"] * n, axis=1)
    assert np.all(ts > 1 - TOL64), "all faces wound to the particle side"
    base, is_random = plane_probe_points(rng, prepared, o, rot, radius)
    h = rng.uniform(0.0, 0.999 * radius, len(base))
    h[::17] = radius * 1e-7                                         # nearly touching the surface
    pts = base + h[:, None] * n
    wall = MeshWall(prepared, *grid_for(prepared, radius), max_radius=radius)
    out = wall.query(pts, radius)
    dist = (pts - o) @ n                                           # the analytic plane distance
    np.testing.assert_array_equal(out["count"], 1)
    np.testing.assert_allclose(out["gap"][:, 0], dist, atol=TOL64, rtol=0)
    np.testing.assert_allclose(out["normal"][:, 0], np.broadcast_to(n, pts.shape), atol=TOL64, rtol=0)
    np.testing.assert_allclose(out["point"][:, 0], pts - dist[:, None] * n, atol=TOL64, rtol=0)
    assert np.all(out["fid"][:, 1:] == -1)
    assert wall.overflow_count() == 0
    # the NumPy reference agrees: counts and geometry everywhere, features wherever no tie is broken
    for i in range(len(pts)):
        ref = mesh_contacts_np(pts[i], radius, prepared)
        assert len(ref["gap"]) == 1
        assert abs(ref["gap"][0] - out["gap"][i, 0]) <= TOL64
        np.testing.assert_allclose(ref["normal"][0], out["normal"][i, 0], atol=TOL64, rtol=0)
        np.testing.assert_allclose(ref["point"][0], out["point"][i, 0], atol=TOL64, rtol=0)
        if is_random[i]:
            assert ref["fid"][0] == out["fid"][i, 0] < prepared["n_faces"]
    # a sphere out of reach: none
    far = wall.query(o + 0.5 * rot[:, 0] + 0.5 * rot[:, 1] + 1.001 * radius * n, radius)
    assert far["count"][0] == 0 and far["fid"][0, 0] == -1
    if radius > 0.125:
        # why the rule asks every face at a feature: the weaker rule (drop an edge only for an adjacent
        # face contact) keeps the edges and vertices of farther triangles within the patch
        extra = [len(mesh_contacts_np(pts[i], radius, prepared, rule="adjacent")["gap"]) for i in range(0, 60)]
        assert max(extra) > 1


def test_behind_face_is_pushed_back(ti_f64):
    """A centre just behind a face gets the face normal and a negative gap (one-sided wall)."""
    v, f = plane_mesh((0, 0, 0), (1, 0, 0), (0, 1, 0), 4, 4)
    prepared = prepare_mesh(v, f)
    wall = MeshWall(prepared, *grid_for(prepared, 0.1), max_radius=0.1)
    out = wall.query([[0.4, 0.6, -0.02]], 0.1)
    assert out["count"][0] == 1
    assert abs(out["gap"][0, 0] + 0.02) < TOL64
    np.testing.assert_allclose(out["normal"][0, 0], [0, 0, 1], atol=TOL64, rtol=0)


def test_tube_against_analytic_cylinder(ti_f64):
    """Spheres inside a tessellated tube, touching its wall. The faces lie between the cylinder and the
    inscribed cylinder of radius R cos(pi / n): the nearest contact's gap is within the sagitta
    s = R (1 - cos(pi / n)) below the analytic gap R - rho, and its normal within pi / n of the analytic
    inward normal; no contact is nearer than R - rho - s. A centre over a fold line (concave) touches
    both faces: two contacts."""
    R, L, n_around, r = 0.5, 1.0, 24, 0.05
    sag = R * (1 - np.cos(np.pi / n_around))
    v, f = tube_mesh((0, 0, 0), (0, 0, 1), R, L, n_around, 6, inward=True)
    prepared = prepare_mesh(v, f)
    centroid = prepared["tri"].mean(axis=1)
    radial = centroid.copy()
    radial[:, 2] = 0
    assert np.all(np.sum(prepared["normal"] * radial, axis=1) < 0), "normals point to the axis"
    rng = np.random.default_rng(3)
    m = 400
    theta = rng.uniform(0, 2 * np.pi, m)
    theta[:40] = 2 * np.pi * rng.integers(0, n_around, 40) / n_around                 # over a fold line
    theta[40:80] = 2 * np.pi * (rng.integers(0, n_around, 40) + 0.5) / n_around       # over a face's midline
    gap_c = rng.uniform(0.2 * r, 0.9 * r, m)                  # analytic gap R - rho
    rho = R - gap_c
    z = rng.uniform(0.2, 0.8, m)
    pts = np.c_[rho * np.cos(theta), rho * np.sin(theta), z]
    wall = MeshWall(prepared, *grid_for(prepared, r), max_radius=r)
    out = wall.query(pts, r)
    cnt = out["count"]
    assert np.all((cnt >= 1) & (cnt <= 2))
    inward = -np.c_[np.cos(theta), np.sin(theta), np.zeros(m)]
    # a face whose midline is at angle alpha from the centre's direction gives a contact only if the
    # foot point is inside it, rho sin(alpha) <= R sin(pi / n): alpha <= alpha_max, slightly above pi / n
    alpha_max = np.arcsin(np.minimum(1, R * np.sin(np.pi / n_around) / rho))
    for i in range(m):
        g = out["gap"][i, :cnt[i]]
        assert gap_c[i] - sag - TOL64 <= g.min() <= gap_c[i] + TOL64, (i, g, gap_c[i])
        assert np.all(g >= gap_c[i] - sag - TOL64)
        assert np.all(g <= R * np.cos(np.pi / n_around) - rho[i] * np.cos(alpha_max[i]) + TOL64)
        cosang = out["normal"][i, :cnt[i]] @ inward[i]
        assert np.all(cosang >= np.cos(alpha_max[i]) - TOL64)
        assert cosang.max() >= np.cos(np.pi / n_around) - TOL64    # the nearest face: within pi / n
        ref = mesh_contacts_np(pts[i], r, prepared)
        assert len(ref["gap"]) == cnt[i]
        np.testing.assert_allclose(np.sort(ref["gap"]), np.sort(g), atol=TOL64, rtol=0)
    # over a fold line: two face contacts, each at (R - rho) cos(pi / n) from the centre
    np.testing.assert_array_equal(cnt[:40], 2)
    assert np.all(out["fid"][:40, :2] < prepared["n_faces"])
    np.testing.assert_allclose(out["gap"][:40, :2], np.repeat((gap_c[:40] * np.cos(np.pi / n_around))[:, None], 2, 1),
                               atol=TOL64, rtol=0)
    # over a midline: one contact at R cos(pi / n) - rho, the analytic gap less the sagitta
    np.testing.assert_array_equal(cnt[40:80], 1)
    np.testing.assert_allclose(out["gap"][40:80, 0], gap_c[40:80] - sag, atol=TOL64, rtol=0)
    np.testing.assert_allclose(out["normal"][40:80, 0], inward[40:80], atol=TOL64, rtol=0)


def fold(rng, convex):
    """Two tessellated unit squares meeting at the y axis at 90 degrees: a concave corner (floor z = 0
    over x > 0, wall x = 0 over z > 0, normals +z and +x) or a convex step (floor z = 0 over x < 0,
    side x = 0 over z < 0, normals +z and +x)."""
    if convex:
        v1, f1 = plane_mesh((-1, 0, 0), (1, 0, 0), (0, 1, 0), 5, 6, jitter=0.1, rng=rng)
        v2, f2 = plane_mesh((0, 0, -1), (0, 1, 0), (0, 0, 1), 6, 5, jitter=0.1, rng=rng)
    else:
        v1, f1 = plane_mesh((0, 0, 0), (1, 0, 0), (0, 1, 0), 5, 6, jitter=0.1, rng=rng)
        v2, f2 = plane_mesh((0, 0, 0), (0, 1, 0), (0, 0, 1), 6, 5, jitter=0.1, rng=rng)
    v, f = merge_vertices(np.concatenate([v1, v2]), np.concatenate([f1, f2 + len(v1)]))
    prepared = prepare_mesh(v, f)
    assert np.sum(prepared["edge_faces"][:, 1] >= 0) > 0
    return prepared


def test_concave_corner_two_contacts_convex_edge_one(ti_f64):
    rng = np.random.default_rng(4)
    r = 0.1
    # concave: a sphere within r of both planes touches both: two face contacts, normals +x and +z
    prepared = fold(rng, convex=False)
    wall = MeshWall(prepared, *grid_for(prepared, r), max_radius=r)
    m = 100
    a, b, y = rng.uniform(0.01, 0.099, m), rng.uniform(0.01, 0.099, m), rng.uniform(0.15, 0.85, m)
    out = wall.query(np.c_[a, y, b], r)
    np.testing.assert_array_equal(out["count"], 2)
    gx = out["gap"][np.arange(m), np.argmax(out["normal"][:, :2, 0], axis=1)]
    gz = out["gap"][np.arange(m), np.argmax(out["normal"][:, :2, 2], axis=1)]
    np.testing.assert_allclose(gx, a, atol=TOL64, rtol=0)
    np.testing.assert_allclose(gz, b, atol=TOL64, rtol=0)
    one = wall.query(np.c_[a, y, b + r], r)             # now beyond reach of the floor
    np.testing.assert_array_equal(one["count"], 1)
    np.testing.assert_allclose(one["normal"][:, 0], np.broadcast_to([1.0, 0, 0], (m, 3)), atol=TOL64, rtol=0)
    # convex: beyond the edge, one edge contact at the distance to the edge line
    prepared = fold(rng, convex=True)
    wall = MeshWall(prepared, *grid_for(prepared, r), max_radius=r)
    ang = rng.uniform(0.02, np.pi / 2 - 0.02, m)
    d = rng.uniform(0.01, 0.099, m)
    pts = np.c_[d * np.cos(ang), y, d * np.sin(ang)]
    out = wall.query(pts, r)
    np.testing.assert_array_equal(out["count"], 1)
    assert np.all(out["fid"][:, 0] >= prepared["n_faces"])
    np.testing.assert_allclose(out["gap"][:, 0], d, atol=TOL64, rtol=0)
    np.testing.assert_allclose(out["normal"][:, 0], np.c_[np.cos(ang), np.zeros(m), np.sin(ang)], atol=TOL64, rtol=0)
    for i in range(0, m, 10):
        assert len(mesh_contacts_np(pts[i], r, prepared)["gap"]) == 1


def test_overflow_is_reported(ti_f64):
    """A sphere on the axis of a hexagonal tube touching all six sides: count 6 > K, the K deepest
    returned, and the overflow recorded."""
    R = 0.5
    v, f = tube_mesh((0, 0, 0), (0, 0, 1), R, 1.0, 6, 1, inward=True)
    prepared = prepare_mesh(v, f)
    wall = MeshWall(prepared, *grid_for(prepared, 0.5), max_radius=0.5)
    out = wall.query([[0.0, 0.0, 0.5]], 0.45)
    assert out["count"][0] == 6 and wall.overflow_count() == 6
    assert len(set(out["fid"][0].tolist())) == K and np.all(out["fid"][0] >= 0)
    np.testing.assert_allclose(out["gap"][0], R * np.cos(np.pi / 6), atol=TOL64, rtol=0)
    wall.reset_overflow()
    assert wall.overflow_count() == 0


def test_flat_plane_f32(ti_f32):
    """The same rule in f32: one contact; distance and normal to 1e-5 (f32 rounding, 1.2e-7 relative,
    of coordinates of order 1, amplified by the closest-point arithmetic)."""
    rng = np.random.default_rng(6)
    prepared, o, n, rot = tilted_plane(rng, n=6)
    base, _ = plane_probe_points(rng, prepared, o, rot, 0.1, n_random=200)
    h = rng.uniform(0.001, 0.099, len(base))
    pts = base + h[:, None] * n
    wall = MeshWall(prepared, *grid_for(prepared, 0.1), max_radius=0.1)
    out = wall.query(pts, 0.1)
    np.testing.assert_array_equal(out["count"], 1)
    np.testing.assert_allclose(out["gap"][:, 0], (pts - o) @ n, atol=1e-5)
    np.testing.assert_allclose(out["normal"][:, 0], np.broadcast_to(n, pts.shape), atol=1e-5)


# ---------------------------------------------------------------------------------------- STL, checks
