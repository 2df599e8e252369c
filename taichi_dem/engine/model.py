"""The static description of a scene: what it *is*, never what changes each step.

Built by ``scenes/`` and handed to :class:`taichi_dem.engine.simulation.Simulation`. All SI units.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from .contact import damping_factor, stiffness_factor
from .moving_walls import Coil, Mesh, Sink
from .params import ParameterError

G = 9.81  # m/s^2, standard gravity used for peak accelerations Gamma


def spherocylinder_mass(radius, half_shaft, density):
    """Mass (kg) of spherocylinders: rho (pi D^2 lambda / 4 + pi D^3 / 6), lambda = 2 half_shaft."""
    d = 2.0 * np.asarray(radius, float)
    lam = 2.0 * np.asarray(half_shaft, float)
    return np.asarray(density, float) * (math.pi * d ** 2 * lam / 4.0 + math.pi * d ** 3 / 6.0)


def spherocylinder_inertia(radius, half_shaft, density):
    """Principal moments (I_perp, I_axis) in kg m^2 of thesis eq 1.10 (body z axis = shaft)."""
    d = 2.0 * np.asarray(radius, float)
    lam = 2.0 * np.asarray(half_shaft, float)
    rho = np.asarray(density, float)
    pi = math.pi
    i_perp = (pi * rho * d ** 2 * lam ** 3 / 48.0 + 3.0 * pi * rho * d ** 4 * lam / 64.0
              + pi * rho * d ** 5 / 60.0 + pi * rho * d ** 3 * lam ** 2 / 24.0)
    i_axis = pi * rho * d ** 4 * lam / 32.0 + pi * rho * d ** 5 / 60.0
    return i_perp, i_axis


@dataclasses.dataclass
class Particles:
    """Initial particle set; N rows (all particles ever created)."""
    position: np.ndarray            # (N,3) m, shaft centre
    radius: np.ndarray              # (N,) m, half the diameter D
    half_shaft: np.ndarray          # (N,) m, half the shaft length lambda (0 = sphere)
    density: np.ndarray             # (N,) kg/m^3
    species: np.ndarray             # (N,) int, index into the contact tables
    tag: np.ndarray | None = None   # (N,) int, user label (initial layer, tracer)
    orientation: np.ndarray | None = None       # (N,4) w,x,y,z; body z axis = shaft
    velocity: np.ndarray | None = None          # (N,3) m/s
    angular_velocity: np.ndarray | None = None  # (N,3) rad/s, world frame

    def __post_init__(self):
        # a scalar radius (as every other per-particle value but the position) is broadcast
        n = np.size(self.radius) if np.ndim(self.radius) else np.size(self.position) // 3
        self.position = np.asarray(self.position, float).reshape(n, 3)
        self.radius = np.broadcast_to(np.asarray(self.radius, float), (n,)).reshape(n).copy()
        self.half_shaft = np.broadcast_to(np.asarray(self.half_shaft, float), (n,)).copy()
        self.density = np.broadcast_to(np.asarray(self.density, float), (n,)).copy()
        self.species = np.broadcast_to(np.asarray(self.species, np.int32), (n,)).copy()
        self.tag = np.zeros(n, np.int32) if self.tag is None else np.asarray(self.tag, np.int32).reshape(n)
        if self.orientation is None:
            self.orientation = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        self.orientation = np.asarray(self.orientation, float).reshape(n, 4)
        self.orientation /= np.linalg.norm(self.orientation, axis=1, keepdims=True)
        self.velocity = np.zeros((n, 3)) if self.velocity is None else np.asarray(self.velocity, float).reshape(n, 3)
        self.angular_velocity = (np.zeros((n, 3)) if self.angular_velocity is None
                                 else np.asarray(self.angular_velocity, float).reshape(n, 3))
        if n == 0:
            raise ParameterError("the scene has no particles")
        if not np.all(np.isfinite(self.position)):
            raise ParameterError("particle positions are not all finite")
        if np.any(self.radius <= 0) or not np.all(np.isfinite(self.radius)):
            i = int(np.argmin(self.radius))
            raise ParameterError(f"particle {i} has radius {self.radius[i]:g} m: radii must be > 0")
        if np.any(self.half_shaft < 0):
            i = int(np.argmin(self.half_shaft))
            raise ParameterError(f"particle {i} has half_shaft {self.half_shaft[i]:g} m: must be >= 0")
        if np.any(self.density <= 0):
            raise ParameterError("particle densities must be > 0 kg/m^3")

    @property
    def n(self) -> int:
        return len(self.radius)

    @property
    def mass(self) -> np.ndarray:
        return spherocylinder_mass(self.radius, self.half_shaft, self.density)

    @property
    def bounding_radius(self) -> np.ndarray:
        return self.radius + self.half_shaft


@dataclasses.dataclass
class ContactLaw:
    """Per-species-pair e, t_c (s), mu, and per-species wall values (thesis PLM02 parametrisation)."""
    restitution: np.ndarray        # (S,S)
    contact_time: np.ndarray       # (S,S) s
    friction: np.ndarray           # (S,S) particle-particle Coulomb coefficient
    wall_restitution: np.ndarray   # (S,)
    wall_contact_time: np.ndarray  # (S,) s
    wall_friction: np.ndarray      # (S,) particle-wall Coulomb coefficient
    kt_over_kn: float = 2.0 / 7.0
    ct_over_cn: float = 0.5
    clamp_normal: bool = False     # f_n >= 0: no attraction at the end of a damped contact
    # a rod's simultaneous wall contacts share its mass: each of n gets the k_n, c_n of m / n (a rod landing
    # flat then rebounds with the law's e and t_c); False: each gets the full mass's (the per-contact rule)
    share_wall_mass: bool = False
    # rolling resistance (Ai et al. 2011's model A, the constant directional torque; LIGGGHTS'
    # rolling_friction cdt): a torque mu_r k_n xi_n r_eff against the relative rolling spin of each
    # contact, r_eff = r1 r2 / (r1 + r2) for pairs, r for walls. 0: none (nothing of it compiles)
    rolling_friction: float = 0.0
    wall_rolling_friction: float | None = None   # None: rolling_friction

    @property
    def wall_rolling(self) -> float:
        return float(self.rolling_friction if self.wall_rolling_friction is None else self.wall_rolling_friction)

    @property
    def has_rolling(self) -> bool:
        return self.rolling_friction > 0 or self.wall_rolling > 0

    @classmethod
    def uniform(cls, n_species: int, restitution: float, contact_time: float, friction: float,
                wall_friction: float | None = None, wall_restitution: float | None = None,
                wall_contact_time: float | None = None, **kw) -> "ContactLaw":
        s = n_species
        return cls(np.full((s, s), restitution), np.full((s, s), contact_time), np.full((s, s), friction),
                   np.full(s, restitution if wall_restitution is None else wall_restitution),
                   np.full(s, contact_time if wall_contact_time is None else wall_contact_time),
                   np.full(s, friction if wall_friction is None else wall_friction), **kw)

    def validate(self):
        for name in ("restitution", "contact_time", "friction"):
            v = np.asarray(getattr(self, name), float)
            if v.ndim != 2 or v.shape[0] != v.shape[1] or not np.array_equal(v, v.T):
                raise ParameterError(f"{name} table must be square and symmetric (the pair (a, b) is the pair "
                                     f"(b, a)), got {v.tolist()}")
        for name in ("restitution", "wall_restitution"):
            v = np.asarray(getattr(self, name))
            if np.any(v <= 0) or np.any(v > 1):
                raise ParameterError(f"{name} {v.min():g}..{v.max():g} outside the allowed range (0, 1]")
        for name in ("contact_time", "wall_contact_time"):
            if np.any(np.asarray(getattr(self, name)) <= 0):
                raise ParameterError(f"{name} must be > 0 s")
        for name in ("friction", "wall_friction"):
            if np.any(np.asarray(getattr(self, name)) < 0):
                raise ParameterError(f"{name} must be >= 0")
        for name, v in (("rolling_friction", self.rolling_friction), ("wall_rolling_friction", self.wall_rolling)):
            if not (v >= 0 and math.isfinite(v)):
                raise ParameterError(f"{name}={v!r} must be >= 0 and finite")
        if not self.kt_over_kn > 0:
            raise ParameterError(f"kt_over_kn={self.kt_over_kn:g} must be > 0")
        if not self.ct_over_cn >= 0:
            raise ParameterError(f"ct_over_cn={self.ct_over_cn:g} must be >= 0")

    def tables(self):
        """(S,S) and (S,) arrays of k_n/m_eff (1/s^2), c_n/m_eff (1/s) and mu for pairs and walls."""
        kf = np.vectorize(stiffness_factor)
        cf = np.vectorize(damping_factor)
        return (kf(self.restitution, self.contact_time), cf(self.restitution, self.contact_time),
                np.asarray(self.friction, float),
                kf(self.wall_restitution, self.wall_contact_time), cf(self.wall_restitution, self.wall_contact_time),
                np.asarray(self.wall_friction, float))

    def min_contact_time(self) -> float:
        return float(min(np.min(self.contact_time), np.min(self.wall_contact_time)))


@dataclasses.dataclass(frozen=True)
class Plane:
    """Half-space wall: particles live where (x - point) . normal >= 0; gone from time ``until`` (s) on
    if given (a gate, e.g. the canister's exit closed while it is filled); with ``extent`` (m) only a
    disc of that radius about ``point`` (a lid over an opening), infinite otherwise."""
    point: tuple
    normal: tuple
    moves: bool = True   # follows the container vibration
    name: str = "wall"
    until: float | None = None
    extent: float | None = None

    def covers(self, x: np.ndarray) -> np.ndarray:
        """Which points (N,3) the wall's extent covers (all for an infinite plane)."""
        if self.extent is None:
            return np.ones(len(x), bool)
        n = np.asarray(self.normal, float) / np.linalg.norm(self.normal)
        d = np.asarray(x, float) - np.asarray(self.point, float)
        return np.linalg.norm(d - np.outer(d @ n, n), axis=1) <= self.extent


@dataclasses.dataclass(frozen=True)
class Cylinder:
    """Inside of a vertical cylinder (axis along z) of given radius (m) centred at (x, y)."""
    centre: tuple
    radius: float
    moves: bool = True
    name: str = "cylinder"


@dataclasses.dataclass(frozen=True)
class Vibration:
    """Sinusoidal container motion z_c(t) = A sin(2 pi f (t - start_time)) along ``direction``,
    A = Gamma g / (2 pi f)^2, for t >= start_time (at rest before)."""
    frequency: float            # Hz
    peak_acceleration: float    # Gamma, in units of g
    start_time: float = 0.0     # s
    direction: tuple = (0.0, 0.0, 1.0)
    duration: float | None = None  # s of shaking, then back at rest at the next zero crossing

    @property
    def amplitude(self) -> float:
        return self.peak_acceleration * G / (2 * math.pi * self.frequency) ** 2

    def offset_velocity(self, t: float):
        """Container displacement (m) and velocity (m/s) along ``direction`` at time t."""
        tau = t - self.start_time
        if tau < 0 or (self.duration is not None and tau > self.duration):
            return 0.0, 0.0
        w = 2 * math.pi * self.frequency
        return self.amplitude * math.sin(w * tau), self.amplitude * w * math.cos(w * tau)


@dataclasses.dataclass
class Model:
    """A scene ready to simulate."""
    particles: Particles
    contact: ContactLaw
    dt: float                                   # s
    planes: Sequence[Plane] = ()
    cylinder: Cylinder | None = None
    vibration: Vibration | None = None
    periodic: tuple = (None, None)              # period (m) along x and y, or None; cell [origin, origin+L)
    periodic_origin: tuple = (0.0, 0.0)
    gravity: tuple = (0.0, 0.0, -G)             # m/s^2
    domain: tuple | None = None                 # (lo(3), hi(3)) box for the cell grid (m)
    skin: float | None = None                   # Verlet skin (m); default 0.2 x mean bounding diameter
    container: dict | None = None               # outline for the renderer
    neighbour_capacity: int | None = None       # initial neighbours per particle (grows on overflow)
    coils: Sequence[Coil] = ()                  # helical wires (the canister's dosing coil)
    meshes: Sequence[Mesh] = ()                 # triangle-mesh walls
    sinks: Sequence[Sink] = ()                  # regions that take particles out of the run

    @property
    def has_rods(self) -> bool:
        return bool(np.any(self.particles.half_shaft > 0))

    def stability_limit(self) -> float:
        """Largest accepted time step (s): t_c / 10 for the shortest contact time (SPEC §2, n >= 10)."""
        return self.contact.min_contact_time() / 10.0

    def validate(self):
        self.contact.validate()
        s = int(self.particles.species.max()) + 1
        if self.contact.restitution.shape != (s, s) or self.contact.wall_restitution.shape[0] < s:
            raise ParameterError(f"contact tables cover {self.contact.restitution.shape[0]} species, "
                                 f"the particles use {s}")
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise ParameterError(f"time step dt={self.dt!r} s must be > 0")
        lim = self.stability_limit()
        if self.dt > lim * (1 + 1e-9):
            raise ParameterError(f"time step dt={self.dt:.4g} s is past the stability limit {lim:.4g} s "
                                 f"(t_c/10 for the shortest contact time t_c={self.contact.min_contact_time():.4g} s)")
        for k, L in enumerate(self.periodic):
            if L is not None:
                need = 2 * (2 * self.particles.bounding_radius.max())
                if L < need:
                    raise ParameterError(f"periodic length {L:g} m along {'xy'[k]} is shorter than "
                                         f"4 bounding radii ({need:g} m)")
        if self.vibration is not None:
            v = self.vibration
            if not (v.frequency > 0 and v.peak_acceleration >= 0):
                raise ParameterError("vibration frequency must be > 0 Hz and peak_acceleration >= 0")
        for w in (*self.coils, *self.meshes, *self.sinks):
            w.validate()
        if self.contact.has_rolling:
            if self.has_rods:
                raise ParameterError("rolling resistance takes spheres only: a rod's own shape resists rolling "
                                     "(set rolling_friction to 0)")
            turning = [w.name for w in (*self.coils, *self.meshes) if w.rotation is not None]
            if turning:
                raise ParameterError(f"rolling resistance against a turning wall ({turning[0]}) is not implemented: "
                                     "the wall's own spin would have to be taken off the bead's")
        if self.has_rods and (self.coils or self.meshes):
            raise ParameterError("coil and mesh walls take spheres only: contacts of rods' shaft ends with a coil "
                                 "or triangles are not implemented")
        self._check_inside()

    def _check_inside(self):
        """Every particle's shaft must start on the inner side of every wall, and outside every sink."""
        p = self.particles
        for s in self.sinks:
            inside = np.all((p.position >= np.asarray(s.lo)) & (p.position <= np.asarray(s.hi)), axis=1)
            if inside.any():
                i = int(np.flatnonzero(inside)[0])
                raise ParameterError(f"{int(inside.sum())} particles generated inside sink '{s.name}' (they would be "
                                     f"taken out at once): particle {i} at {np.round(p.position[i], 5).tolist()} m")
        ax = quat_axis_np(p.orientation)
        for sign in (-1.0, 1.0):
            ends = p.position + sign * p.half_shaft[:, None] * ax
            for w in self.planes:
                d = (ends - np.asarray(w.point)) @ np.asarray(w.normal, float)
                bad = np.nonzero((d < 0) & w.covers(ends))[0]
                if len(bad):
                    i = int(bad[0])
                    raise ParameterError(f"{len(bad)} particles generated outside the container: particle {i} at "
                                         f"{np.round(p.position[i], 5).tolist()} m is behind wall '{w.name}'")
            if self.cylinder is not None:
                c = self.cylinder
                rho = np.hypot(ends[:, 0] - c.centre[0], ends[:, 1] - c.centre[1])
                bad = np.nonzero(rho > c.radius)[0]
                if len(bad):
                    i = int(bad[0])
                    raise ParameterError(f"{len(bad)} particles generated outside the container: particle {i} "
                                         f"at {np.round(p.position[i], 5).tolist()} m is outside cylinder "
                                         f"'{c.name}' (radius {c.radius:g} m)")


def quat_axis_np(q: np.ndarray) -> np.ndarray:
    """World direction of the body z axis for quaternions (N,4) w,x,y,z."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)


def quat_from_axis_np(axis: np.ndarray) -> np.ndarray:
    """Quaternions (N,4) turning the body z axis onto the given unit directions (N,3)."""
    axis = np.asarray(axis, float).reshape(-1, 3)
    axis = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    z = np.array([0.0, 0.0, 1.0])
    q = np.zeros((len(axis), 4))
    for i, a in enumerate(axis):
        c = float(np.dot(z, a))
        if c < -1 + 1e-12:
            q[i] = [0.0, 1.0, 0.0, 0.0]
            continue
        v = np.cross(z, a)
        q[i] = [1 + c, *v]
        q[i] /= np.linalg.norm(q[i])
    return q
