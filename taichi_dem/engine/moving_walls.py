"""Static descriptions of the canister's walls (thesis ch. 5): rotation schedules, the helix coil,
triangle meshes and sinks. Part of the frozen :class:`~taichi_dem.engine.model.Model`; the kernels
that use them are in :mod:`.walls` and :mod:`.container`. All SI units, angles in radians.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .params import ParameterError

MERGE_TOL = 1e-9     # m: a mesh's vertices closer than this are one (a mesh built triangle by triangle)


@dataclasses.dataclass(frozen=True)
class Rotation:
    """Rotation about a wall's axis at ``rpm`` (revolutions per minute, sign: right hand about the
    axis), switched on for ``on_time`` s and off for ``off_time`` s in turn from ``start_time`` (the
    thesis' dose: 2.24 s at 90 rpm, then 0.32 s at rest, §5.5.2); at rest before ``start_time`` and
    after ``cycles`` cycles (None: for ever). ``on_time`` None: turning all the time."""
    rpm: float
    on_time: float | None = None
    off_time: float = 0.0
    start_time: float = 0.0
    cycles: int | None = None

    @property
    def omega(self) -> float:
        """Angular speed while on (rad/s)."""
        return 2.0 * math.pi * self.rpm / 60.0

    @property
    def period(self) -> float:
        return (self.on_time or 0.0) + self.off_time

    def turning_time(self, t: float) -> float:
        """Seconds spent turning between ``start_time`` and t (the kernels' ``rotation_state``)."""
        tau = t - self.start_time
        if tau <= 0.0:
            return 0.0
        if self.on_time is None:
            return tau
        k = math.floor(tau / self.period)
        if self.cycles is not None and k >= self.cycles:
            return self.cycles * self.on_time
        return k * self.on_time + min(tau - k * self.period, self.on_time)

    def angle(self, t: float) -> float:
        return self.omega * self.turning_time(t)

    def is_turning(self, t: float) -> bool:
        tau = t - self.start_time
        if tau < 0.0:
            return False
        if self.on_time is None:
            return True
        k = math.floor(tau / self.period)
        return (self.cycles is None or k < self.cycles) and tau - k * self.period < self.on_time

    def validate(self, name: str):
        if not math.isfinite(self.rpm):
            raise ParameterError(f"{name}: rpm {self.rpm!r} must be finite")
        if self.on_time is not None and not (self.on_time > 0 and self.off_time >= 0):
            raise ParameterError(f"{name}: on_time must be > 0 s and off_time >= 0 s")


def unit(v, name: str) -> tuple:
    a = np.asarray(v, float).reshape(3)
    n = float(np.linalg.norm(a))
    if not (n > 0 and math.isfinite(n)):
        raise ParameterError(f"{name}: the axis {a.tolist()} has no direction")
    return tuple(float(c) for c in a / n)


@dataclasses.dataclass(frozen=True)
class Coil:
    """A helical wire (§5.5.1): centre line c(s) = origin + CR (cos th u + sin th v) + s w, s in [0, L],
    th = handed 2 pi s / pitch + phase + rotation angle(t); the wire of radius ``wire_radius`` with
    hemispherical ends; (u, v, w) from :func:`taichi_dem.engine.walls.helix.helix_frame_np` of ``axis``."""
    origin: tuple                   # m, the axis point at s = 0
    axis: tuple                     # direction of w (normalised on use)
    coil_radius: float              # m, CR: axis to the wire's centre line
    pitch: float                    # m, P
    length: float                   # m, L along the axis
    wire_radius: float              # m, WR
    handed: int = 1                 # +1 right-handed, -1 left-handed
    phase: float = 0.0              # rad at rest, t <= rotation.start_time
    rotation: Rotation | None = None
    name: str = "coil"
    friction: float | None = None   # Coulomb coefficient of the particle-wire contacts (None: the wall law's)
    # N: the wire gives way at this normal force on a particle and pushes no harder however deep it
    # goes (a coil that bends; None: rigid)
    yield_force: float | None = None

    def validate(self):
        unit(self.axis, self.name)
        if self.friction is not None and not (self.friction >= 0 and math.isfinite(self.friction)):
            raise ParameterError(f"{self.name}: friction={self.friction!r} must be >= 0")
        if self.yield_force is not None and not (0 < self.yield_force < math.inf):
            raise ParameterError(f"{self.name}: yield_force={self.yield_force!r} N must be > 0 and finite")
        for k in ("coil_radius", "pitch", "length", "wire_radius"):
            v = getattr(self, k)
            if not (v > 0 and math.isfinite(v)):
                raise ParameterError(f"{self.name}: {k}={v!r} m must be > 0")
        if self.pitch <= 2 * self.wire_radius:
            raise ParameterError(f"{self.name}: pitch {self.pitch:g} m is not above the wire diameter "
                                 f"{2 * self.wire_radius:g} m (the turns would overlap)")
        if self.wire_radius >= self.coil_radius:
            raise ParameterError(f"{self.name}: wire_radius {self.wire_radius:g} m must be below coil_radius "
                                 f"{self.coil_radius:g} m")
        if self.handed not in (1, -1):
            raise ParameterError(f"{self.name}: handed must be +1 or -1")
        if self.rotation is not None:
            self.rotation.validate(self.name)


@dataclasses.dataclass(frozen=True, eq=False)
class Mesh:
    """A wall of triangles: ``vertices`` (V,3) m and ``faces`` (T,3) vertex indices, each face's normal
    (right hand on its vertex order) pointing to where particles live; turning about
    (``origin``, ``axis``) with ``rotation`` if given, static otherwise."""
    vertices: np.ndarray
    faces: np.ndarray
    name: str = "mesh"
    origin: tuple = (0.0, 0.0, 0.0)
    axis: tuple = (1.0, 0.0, 0.0)
    rotation: Rotation | None = None

    def validate(self):
        v = np.asarray(self.vertices, float)
        f = np.asarray(self.faces)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise ParameterError(f"mesh {self.name}: needs vertices (V,3) and at least one face (T,3)")
        if f.min() < 0 or f.max() >= len(v):
            raise ParameterError(f"mesh {self.name}: a face names a vertex outside 0..{len(v) - 1}")
        if not np.all(np.isfinite(v)):
            raise ParameterError(f"mesh {self.name}: vertices are not all finite")
        from .walls.mesh_prep import MeshError, merge_vertices, prepare_mesh
        try:                                    # degenerate triangles, non-manifold edges, flipped winding
            prepare_mesh(*merge_vertices(v, f, MERGE_TOL), name=self.name)
        except MeshError as e:
            raise ParameterError(str(e)) from None
        if self.rotation is not None:
            unit(self.axis, self.name)
            self.rotation.validate(self.name)


@dataclasses.dataclass(frozen=True)
class Sink:
    """An axis-aligned box (m) where a particle whose centre enters is taken out of the run at once
    (not alive; its time and place recorded), e.g. below the canister's outlet."""
    lo: tuple
    hi: tuple
    name: str = "sink"

    def validate(self):
        lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(hi > lo):
            raise ParameterError(f"sink {self.name}: needs lo < hi in x, y and z")
