"""Orthographic ray-cast renderer of spheres and spherocylinders (Taichi), images with scale metadata.

Per frame, two kernel launches (three parallel loops) on fields allocated once per image size:

1. clear the z-buffer;
2. per particle, loop over the pixels of its projected bounding rectangle, intersect the
   pixel's orthographic ray exactly with the spherocylinder (two end spheres and the
   cylinder between them; a sphere has ``half_shaft = 0``) and keep the front surface with
   ``atomic_min`` on the integer key ``(quantised depth << 32) | particle``: the nearest
   surface wins, ties go to the lower particle index, so the image never depends on thread
   order;
3. per pixel, recompute the winner's surface normal and shade it: ambient + Lambert +
   a small Blinn-Phong highlight from a light at the upper left front, and a dark
   one-pixel outline where the neighbouring pixel shows a farther particle or the
   background, so that touching particles stay apart.

Container outlines (box edges, cylinder rims, the coil) are depth-tested lines drawn on
the host: the front wall is transparent, only its edges show. Views and framing are in
:mod:`taichi_dem.render.framing`, colours in :mod:`taichi_dem.render.colors`, HDF5 runs and
image sequences in :mod:`taichi_dem.render.frames`.
"""

import numpy as np
import taichi as ti

from ..engine import runtime
from .framing import (
    VIEWS,
    container_segments,
    draw_segments,
    framing,
    shaft_axes,
    to_camera_pixels,
    view_basis,
    world_bounds,
)

EMPTY_KEY = 2 ** 63 - 1          # z-buffer value of a pixel no particle covers
_ID_MASK = 2 ** 32 - 1           # low 32 bits of a key: the particle's row in the upload
_DEPTH_LEVELS = 2 ** 30          # depth quantisation of the key (upper bits)
_MISS = 1.0e30
_COLUMNS = 11                    # per particle: X, Y, Z, ax, ay, az, half_shaft, radius (px), B, G, R
DEFAULT_PARTICLE_BGR = (180, 119, 31)
LINE_BGR = (70, 70, 70)

# Shading: light direction towards the light in camera space (X right, Y down, Z away).
_LIGHT = np.array([-0.45, -0.6, -0.66]) / np.linalg.norm([-0.45, -0.6, -0.66])
_HALF = (_LIGHT + [0, 0, -1.0]) / np.linalg.norm(_LIGHT + [0, 0, -1.0])
AMBIENT, DIFFUSE, SPECULAR, SHININESS, OUTLINE_FACTOR = 0.3, 0.7, 0.3, 40.0, 0.2


@ti.func
def _capsule_hit(qx, qy, ax, ay, az, half, r):
    """Front-surface hit of the ray (qx, qy, t), t increasing away from the camera, on a capsule.

    The capsule is centred at the origin with unit axis (ax, ay, az), half shaft ``half`` and
    radius ``r`` (all in pixels). Returns (t, nx, ny, nz): the depth offset of the hit from the
    centre and the outward unit normal; t = 1e30 on a miss. The union's front surface is the
    nearest of the two end spheres' and the infinite cylinder's entry points, the latter counted
    only where its axial coordinate lies on the shaft.
    """
    best = _MISS
    nx = 0.0
    ny = 0.0
    nz = -1.0
    r2 = r * r
    for k in ti.static(range(2)):
        sgn = 1.0 - 2.0 * k
        ex = sgn * half * ax
        ey = sgn * half * ay
        ez = sgn * half * az
        dx = qx - ex
        dy = qy - ey
        d2 = dx * dx + dy * dy
        if d2 <= r2:
            hz = ti.sqrt(r2 - d2)
            t = ez - hz
            if t < best:
                best = t
                nx = dx / r
                ny = dy / r
                nz = -hz / r
    if half > 0.0:
        a = 1.0 - az * az
        if a > 1.0e-6:
            wa = qx * ax + qy * ay
            b = -az * wa
            c = qx * qx + qy * qy - wa * wa - r2
            disc = b * b - a * c
            if disc >= 0.0:
                t = (-b - ti.sqrt(disc)) / a
                s = wa + t * az
                if ti.abs(s) <= half and t < best:
                    best = t
                    nx = (qx - s * ax) / r
                    ny = (qy - s * ay) / r
                    nz = (t - s * az) / r
    return ti.Vector([best, nx, ny, nz])


@ti.data_oriented
class Renderer:
    """Ray-cast renderer for one image size; its fields are allocated once and reused.

    The particle buffer grows (doubling) when a frame has more particles than it holds.
    Taichi must be initialised first (:func:`taichi_dem.engine.runtime.ensure`); the constructor
    initialises it on the CPU in f32 when nothing has.
    """

    def __init__(self, width: int = 1280, height: int = 720):
        if runtime.current() is None:
            runtime.ensure(arch="cpu", precision="f32")
        self.runtime_opts = runtime.current()
        self.width, self.height = int(width), int(height)
        self._zbuf = ti.field(ti.i64, shape=(self.height, self.width))
        self._image = ti.Vector.field(3, ti.u8, shape=(self.height, self.width))
        self._capacity = 0
        self._particles = None
        self._host = None
        self._rows = np.zeros(0, dtype=np.int64)
        self._depth_scale = 1.0
        self._depth_offset = 0.0
        self._reserve(1024)

    def _reserve(self, n: int) -> None:
        if n <= self._capacity:
            return
        cap = max(1024, self._capacity)
        while cap < n:
            cap *= 2
        self._particles = ti.field(ti.f32, shape=(cap, _COLUMNS))
        self._host = np.zeros((cap, _COLUMNS), dtype=np.float32)
        self._capacity = cap

    @ti.kernel
    def _raster(self, part: ti.template(), n: ti.i32, depth_scale: ti.f32, empty: ti.i64):
        for j, i in self._zbuf:
            self._zbuf[j, i] = empty
        w, h = self.width, self.height
        for p in range(n):
            cx, cy, cz = part[p, 0], part[p, 1], part[p, 2]
            ax, ay, az = part[p, 3], part[p, 4], part[p, 5]
            half, r = part[p, 6], part[p, 7]
            ex = ti.abs(ax) * half + r
            ey = ti.abs(ay) * half + r
            i0 = ti.cast(ti.ceil(ti.max(cx - ex, 0.0)), ti.i32)
            i1 = ti.cast(ti.floor(ti.min(cx + ex, w - 1.0)), ti.i32)
            j0 = ti.cast(ti.ceil(ti.max(cy - ey, 0.0)), ti.i32)
            j1 = ti.cast(ti.floor(ti.min(cy + ey, h - 1.0)), ti.i32)
            for j in range(j0, j1 + 1):
                for i in range(i0, i1 + 1):
                    hit = _capsule_hit(i - cx, j - cy, ax, ay, az, half, r)
                    if hit[0] < _MISS:
                        q = ti.cast(ti.max((cz + hit[0]) * depth_scale, 0.0), ti.i64)
                        ti.atomic_min(self._zbuf[j, i], (q << 32) | ti.cast(p, ti.i64))

    @ti.kernel
    def _shade(self, part: ti.template(), background: ti.types.vector(3, ti.f32), outline: ti.i32,
               empty: ti.i64, id_mask: ti.i64):
        light = ti.Vector([_LIGHT[0], _LIGHT[1], _LIGHT[2]])
        halfway = ti.Vector([_HALF[0], _HALF[1], _HALF[2]])
        w, h = self.width, self.height
        for j, i in self._zbuf:
            key = self._zbuf[j, i]
            col = background
            if key != empty:
                p = ti.cast(key & id_mask, ti.i32)
                hit = _capsule_hit(i - part[p, 0], j - part[p, 1], part[p, 3], part[p, 4], part[p, 5],
                                   part[p, 6], part[p, 7])
                nrm = ti.Vector([hit[1], hit[2], hit[3]])
                base = ti.Vector([part[p, 8], part[p, 9], part[p, 10]])
                diffuse = ti.max(nrm.dot(light), 0.0)
                spec = ti.pow(ti.max(nrm.dot(halfway), 0.0), SHININESS)
                col = ti.cast(base * (AMBIENT + DIFFUSE * diffuse) + 255.0 * SPECULAR * spec, ti.f32)
                if outline:
                    edge = 0
                    for k in ti.static(range(4)):
                        ni = i + ti.static((1, -1, 0, 0)[k])
                        nj = j + ti.static((0, 0, 1, -1)[k])
                        if 0 <= ni < w and 0 <= nj < h:
                            nk = self._zbuf[nj, ni]
                            if (nk & id_mask) != (key & id_mask) and nk > key:
                                edge = 1
                    if edge:
                        col = ti.cast(base * OUTLINE_FACTOR, ti.f32)
            for c in ti.static(range(3)):
                self._image[j, i][c] = ti.cast(ti.min(ti.max(col[c] + 0.5, 0.0), 255.0), ti.u8)

    def render(self, positions, orientations, radius, half_shaft=None, colors_bgr=None, view: str = "side",
               bounds=None, container: dict | None = None, alive=None, background_bgr=(255, 255, 255),
               outline: bool = True, line_bgr=LINE_BGR, reserve_px=(0, 0)):
        """Render one frame; returns (image (H, W, 3) uint8 BGR, meta dict).

        positions (N, 3) m; orientations (N, 4) quaternions (w, x, y, z), body z = shaft, or None;
        radius (N,) m; half_shaft (N,) m (0 or None for spheres); colors_bgr (N, 3) uint8 or None
        (one colour for all); bounds [xmin, xmax, ymin, ymax, zmin, zmax] m to frame (default: the
        particles and the container, plus 5 %); container: see
        :func:`taichi_dem.render.framing.container_segments`; alive (N,) bool or None (all).
        ``meta`` follows :mod:`analysis.imagemeta` (pass it to ``write_png``). reserve_px: (right,
        bottom) pixels left out of the framing (for annotations, :mod:`taichi_dem.render.annotate`):
        ``bounds`` is fitted into the rest, the image's upper left part.
        """
        if view not in VIEWS:
            raise ValueError(f"view {view!r} is not one of {', '.join(VIEWS)}")
        positions = np.asarray(positions, dtype=float).reshape(-1, 3)
        n_all = len(positions)
        radius = np.broadcast_to(np.asarray(radius, dtype=float), (n_all,))
        half_shaft = np.zeros(n_all) if half_shaft is None else \
            np.broadcast_to(np.asarray(half_shaft, dtype=float), (n_all,))
        axes = shaft_axes(orientations, n_all)
        rows = np.arange(n_all) if alive is None else np.flatnonzero(np.asarray(alive, dtype=bool))
        if bounds is None:
            bounds = world_bounds(positions[rows], axes[rows], radius[rows], half_shaft[rows], container)
        right, bottom = (int(x) for x in reserve_px)
        meta = framing(view, bounds, max(1, self.width - right), max(1, self.height - bottom))
        s = meta["metres_per_pixel"]
        if colors_bgr is None:
            colors = np.broadcast_to(np.array(DEFAULT_PARTICLE_BGR, dtype=np.float32), (n_all, 3))
        else:
            colors = np.asarray(colors_bgr).reshape(n_all, 3)

        # Upload, in camera pixel space, the particles whose bounding square touches the image.
        cam = to_camera_pixels(positions[rows], meta)
        reach = (radius[rows] + half_shaft[rows]) / s
        on = ((cam[:, 0] + reach >= -1) & (cam[:, 0] - reach <= self.width) &
              (cam[:, 1] + reach >= -1) & (cam[:, 1] - reach <= self.height))
        rows, cam, reach = rows[on], cam[on], reach[on]
        n = len(rows)
        if n >= 2 ** 32:
            raise ValueError("the renderer draws at most 2**32 - 1 particles per frame")
        self._reserve(n)
        depth_offset = float((cam[:, 2] - reach).min()) if n else 0.0
        depth_span = float((cam[:, 2] + reach).max()) - depth_offset if n else 1.0
        self._depth_scale = (_DEPTH_LEVELS - 1) / max(depth_span, 1e-6)
        self._depth_offset = depth_offset
        host = self._host
        host[:n, 0:2] = cam[:, 0:2]
        host[:n, 2] = cam[:, 2] - depth_offset
        host[:n, 3:6] = axes[rows] @ view_basis(view).T
        host[:n, 6] = half_shaft[rows] / s
        host[:n, 7] = radius[rows] / s
        host[:n, 8:11] = colors[rows]
        self._particles.from_numpy(host)
        self._rows = rows

        self._raster(self._particles, n, self._depth_scale, EMPTY_KEY)
        bg = [float(c) for c in background_bgr]
        self._shade(self._particles, ti.Vector(bg), int(bool(outline)), EMPTY_KEY, _ID_MASK)
        image = self._image.to_numpy()

        segs = container_segments(container, view)
        thickness = max(1, int(round(min(self.width, self.height) / 720)))
        if len(segs):
            seg_px = to_camera_pixels(segs.reshape(-1, 3), meta).reshape(-1, 2, 3)
            seg_px[..., 2] -= depth_offset
            draw_segments(image, self.depth(), seg_px, np.array(line_bgr, dtype=np.uint8), thickness)
            # where the container's lines lie in the image, for the analyses (analysis.imagemeta)
            meta.update(walls_px=_segments_2d(seg_px), wall_bgr=[int(c) for c in line_bgr],
                        wall_thickness_px=int(thickness))
        meta.update(background_bgr=[int(c) for c in background_bgr], bounds=[float(b) for b in bounds],
                    n_drawn=int(n))
        return image, meta

    def particle_ids(self) -> np.ndarray:
        """Index (into the last frame's arrays) of the particle seen at each pixel (H, W); -1 for none."""
        key = self._zbuf.to_numpy()
        ids = np.full(key.shape, -1, dtype=np.int64)
        hit = key != EMPTY_KEY
        ids[hit] = self._rows[key[hit] & _ID_MASK]
        return ids

    def depth(self) -> np.ndarray:
        """Depth (H, W) in pixels of the front surface seen at each pixel of the last frame; inf for none."""
        key = self._zbuf.to_numpy()
        out = np.full(key.shape, np.inf)
        hit = key != EMPTY_KEY
        out[hit] = (key[hit] >> 32) / self._depth_scale
        return out


def _segments_2d(seg_px) -> list:
    """Image segments [[u0, v0, u1, v1], ...] (pixel centres, 0.1 px) of 3-D camera-pixel segments
    (K, 2, 3), without repeats and those that project to a point (a ring seen edge-on is one line)."""
    uv = np.round(np.asarray(seg_px)[:, :, :2] * 10.0) / 10.0
    a, b = uv[:, 0], uv[:, 1]
    swap = (a[:, 0] > b[:, 0]) | ((a[:, 0] == b[:, 0]) & (a[:, 1] > b[:, 1]))
    flat = np.where(swap[:, None], np.hstack([b, a]), np.hstack([a, b]))
    flat = np.unique(flat[(flat[:, 0] != flat[:, 2]) | (flat[:, 1] != flat[:, 3])], axis=0)
    return flat.tolist()


_RENDERERS: dict = {}


def get_renderer(width: int = 1280, height: int = 720) -> Renderer:
    """A shared :class:`Renderer` of this size (a new one after Taichi was re-initialised)."""
    key = (int(width), int(height))
    r = _RENDERERS.get(key)
    if r is None or r.runtime_opts is not runtime.current():
        if runtime.current() is not None and r is not None:
            _RENDERERS.clear()
        r = _RENDERERS[key] = Renderer(width, height)
    return r


def render_frame(positions, orientations, radius, half_shaft=None, colors_bgr=None, view: str = "side",
                 width: int = 1280, height: int = 720, bounds=None, container: dict | None = None,
                 alive=None, background_bgr=(255, 255, 255), outline: bool = True, reserve_px=(0, 0)):
    """Render one frame with a shared :class:`Renderer`; returns (image (H, W, 3) uint8 BGR, meta).

    See :meth:`Renderer.render` for the arguments. Initialises Taichi (CPU, f32) if nothing has.
    """
    return get_renderer(width, height).render(positions, orientations, radius, half_shaft, colors_bgr,
                                              view=view, bounds=bounds, container=container, alive=alive,
                                              background_bgr=background_bgr, outline=outline,
                                              reserve_px=reserve_px)

