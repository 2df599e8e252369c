"""Particle builders: lattices, random non-overlapping fills, polydispersity, species and tags.

Pure NumPy; every function takes an explicit ``numpy.random.Generator`` so a scene is
reproducible from its seed. Lengths in metres.
"""
from __future__ import annotations

import math

import numpy as np

from taichi_dem.analysis.discharge import height_layers
from taichi_dem.engine.geometry import segment_distance_np
from taichi_dem.engine.model import quat_from_axis_np
from taichi_dem.engine.params import ParameterError


def uniform_polydisperse(n: int, diameter: float, spread: float, rng) -> np.ndarray:
    """Diameters (m) uniform in diameter * (1 - spread, 1 + spread), e.g. 7.2 mm +- 7.5 %."""
    return diameter * (1.0 - spread + 2.0 * spread * rng.random(n))


def jittered_lattice(counts, spacing: float, origin, jitter: float, rng) -> np.ndarray:
    """Simple cubic lattice points origin + (i, j, k) * spacing, i < counts[0], j < counts[1],
    k < counts[2] (z index fastest), each displaced by a uniform random vector in [-jitter, jitter]^3 (m)."""
    nx, ny, nz = counts
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    pts = np.stack([i.ravel(), j.ravel(), k.ravel()], axis=1) * spacing + np.asarray(origin, float)
    return pts + rng.uniform(-jitter, jitter, size=pts.shape)


def random_orientations(n: int, rng) -> np.ndarray:
    """Isotropic random unit vectors (N,3)."""
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def random_fill(lo, hi, radius, half_shaft, rng, axes=None, max_tries: int = 200, inside=None):
    """Place particles one by one at uniform random, non-overlapping positions in the box [lo, hi].

    radius, half_shaft: (N,) m. axes: (N,3) shaft directions, or None for isotropic random ones.
    The box bounds the whole particle (shaft ends +- radius). ``inside(points)->bool`` may restrict
    further (e.g. a cylinder). Returns (positions (N,3), orientations (N,4)). Raises ParameterError when
    a particle cannot be placed in ``max_tries`` attempts (the region is too small for the particles).
    """
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    radius = np.asarray(radius, float)
    half_shaft = np.asarray(half_shaft, float)
    n = len(radius)
    if axes is None:
        axes = random_orientations(n, rng)
    axes = np.asarray(axes, float).reshape(n, 3)
    br = radius + half_shaft
    cell = 2 * br.max()
    grid: dict[tuple, list] = {}
    pos = np.zeros((n, 3))
    order = np.argsort(-br)  # big ones first
    for idx in order:
        a = axes[idx] * half_shaft[idx]
        ext = np.abs(a) + radius[idx]
        if np.any(hi - lo < 2 * ext):
            raise ParameterError(f"particle {idx} (bounding size {2 * br[idx]:.4g} m) does not fit the "
                                 f"fill region {np.round(hi - lo, 4).tolist()} m")
        for _ in range(max_tries):
            x = lo + ext + rng.random(3) * (hi - lo - 2 * ext)
            if inside is not None and not inside(np.array([x + a, x - a]), radius[idx]):
                continue
            key = tuple((x // cell).astype(int))
            ok = True
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    for dz in (-1, 0, 1):
                        for j in grid.get((key[0] + dx, key[1] + dy, key[2] + dz), ()):
                            d2 = np.sum((pos[j] - x) ** 2)
                            if d2 >= (br[j] + br[idx]) ** 2:
                                continue
                            if half_shaft[idx] == 0 and half_shaft[j] == 0:
                                ok = False
                            elif segment_distance_np(x, a, pos[j], axes[j] * half_shaft[j]) < radius[j] + radius[idx]:
                                ok = False
                            if not ok:
                                break
                        if not ok:
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok:
                pos[idx] = x
                grid.setdefault(key, []).append(idx)
                break
        else:
            raise ParameterError(f"could not place particle {idx} of {n} without overlap in the region "
                                 f"{np.round(lo, 4).tolist()}..{np.round(hi, 4).tolist()} m: it is too full "
                                 f"(enlarge the fill height or reduce the particle count)")
    return pos, quat_from_axis_np(axes)


def rod_lattice(n_per_layer: int, n_layers: int, length: float, diameter: float, gap: float,
                origin, orientation: str = "horizontal", layer_gap: float | None = None,
                y: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Rods of total length L = lambda + D in a planar lattice (x-z plane at y):
    ``horizontal``: shafts along x, end to end with ``gap`` between tips, layers stacked by D + layer_gap;
    ``vertical``: shafts along z, side by side with ``gap`` between them, layers stacked by L + layer_gap.
    Returns (positions (N,3), orientations (N,4)); origin is the lower-left tip corner."""
    layer_gap = gap if layer_gap is None else layer_gap
    ox, oy, oz = origin
    pts, axes = [], []
    for k in range(n_layers):
        for i in range(n_per_layer):
            if orientation == "horizontal":
                pts.append([ox + (i + 0.5) * (length + gap), y, oz + diameter / 2 + k * (diameter + layer_gap)])
                axes.append([1.0, 0.0, 0.0])
            elif orientation == "vertical":
                pts.append([ox + (i + 0.5) * (diameter + gap), y, oz + length / 2 + k * (length + layer_gap)])
                axes.append([0.0, 0.0, 1.0])
            else:
                raise ParameterError(f"rod lattice orientation {orientation!r}: horizontal|vertical")
    return np.asarray(pts, float), quat_from_axis_np(np.asarray(axes, float))


def counts_by_mass_fraction(total_mass: float, fractions, unit_masses) -> list[int]:
    """Particle counts per species so that species s holds fractions[s] of total_mass (kg)."""
    return [max(1, int(round(total_mass * f / m))) for f, m in zip(fractions, unit_masses)]


def counts_by_number_fraction(total: int, fractions) -> list[int]:
    """Particle counts per species from number fractions (largest remainder rounding)."""
    raw = np.asarray(fractions, float) * total
    base = np.floor(raw).astype(int)
    for k in np.argsort(-(raw - base))[: total - base.sum()]:
        base[k] += 1
    return base.tolist()


tags_by_height_layers = height_layers     # the fill's layer tags (analysis.discharge)


def sphere_mass(diameter, density):
    return density * math.pi * np.asarray(diameter, float) ** 3 / 6.0
