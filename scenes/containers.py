"""Shared pieces of the vibrated-container scenes of thesis chapters 2-4 (cereal box, rods, cylinder).

Walls: :func:`box_walls` (floor, four side walls, optional lid), :func:`thin_box_walls` (floor and the
two large walls of a pseudo-2-D box, x periodic). Every wall moves with the container (``moves=True``)
unless asked otherwise, so the whole container follows the sinusoidal vibration.

Per-frame readings: :func:`floor_height` (the floor's current height: the container offset), and
:func:`rod_axes`. Common parameters: :func:`box_params`, :func:`contact_params`, :func:`vibration_params`,
:func:`time_params`, and what the engine makes of them: :func:`contact_law`, :func:`vibration`,
:func:`vibrated_box`; :func:`check_rods_fit` for the rod scenes.
"""
from __future__ import annotations

import math

import numpy as np

from taichi_dem.engine.model import ContactLaw, Model, Plane, Vibration, quat_axis_np
from taichi_dem.engine.params import Param, ParameterError


CEREAL_BOX = (0.193, 0.057, 0.27)   # m, inner length x width x height of the thesis' cereal box (§2.3)


def box_params(x: float, y: float, z: float, x_doc: str = "inner length of the box (large walls along x)",
               y_doc: str = "inner width of the box"):
    """Parameters ``box_x``, ``box_y`` (inner sizes, m) and ``box_z`` (height, m) of an open box."""
    return (
        Param("box_x", x, "m", x_doc, float, 0.0, None, True),
        Param("box_y", y, "m", y_doc, float, 0.0, None, True),
        Param("box_z", z, "m", "height of the box (open top; sets the drawn outline)", float, 0.0, None, True),
    )


def vibrated_box(particles, law: ContactLaw, v: dict, z_top: float) -> Model:
    """The model of ``particles`` in the open box of :func:`box_params` (every wall moving with the
    container), shaken as :func:`vibration`; the cell domain reaches from 2 cm below the floor to ``z_top`` (m)."""
    lx, ly = v["box_x"], v["box_y"]
    return Model(particles=particles, contact=law, dt=steps_dt(v), planes=box_walls(lx, ly), vibration=vibration(v),
                 domain=((0, 0, -0.02), (lx, ly, z_top)), container={"box": [0, lx, 0, ly, 0, v["box_z"]]})


def check_rods_fit(scene: str, v: dict):
    """Refuse rods shorter than their diameter, or too thick for the box's inner width ``box_y``."""
    D, L = v["diameter"], v["length"]
    if L < D:
        raise ParameterError(f"{scene}: length={L:g} m is shorter than diameter={D:g} m")
    if D >= v["box_y"]:
        raise ParameterError(f"{scene}: diameter={D:g} m does not fit box_y={v['box_y']:g} m")


def box_walls(lx: float, ly: float, lid: float | None = None, moves: bool = True, floor_moves: bool = True):
    """Floor z = 0 and side walls x = 0, lx and y = 0, ly (m); a lid at z = ``lid`` if given."""
    walls = [Plane((0, 0, 0), (0, 0, 1), floor_moves, "floor"),
             Plane((0, 0, 0), (1, 0, 0), moves, "x0"), Plane((lx, 0, 0), (-1, 0, 0), moves, "x1"),
             Plane((0, 0, 0), (0, 1, 0), moves, "y0"), Plane((0, ly, 0), (0, -1, 0), moves, "y1")]
    if lid is not None:
        walls.append(Plane((0, 0, lid), (0, 0, -1), moves, "lid"))
    return walls


def thin_box_walls(ly: float, moves: bool = True):
    """Floor z = 0 and the two large walls y = 0, ly of a box that is periodic along x."""
    return [Plane((0, 0, 0), (0, 0, 1), moves, "floor"),
            Plane((0, 0, 0), (0, 1, 0), moves, "y0"), Plane((0, ly, 0), (0, -1, 0), moves, "y1")]


def floor_height(s) -> float:
    """Current height of the container floor (m): z of ``container_offset`` (floor at z = 0 at rest)."""
    return float(np.asarray(s["container_offset"])[2])


def rod_axes(s) -> np.ndarray:
    return quat_axis_np(np.asarray(s["orientation"], float))


def steps_dt(v: dict) -> float:
    """Time step dt = contact_time / steps_per_contact (s)."""
    return v["contact_time"] / v["steps_per_contact"]


def contact_params(restitution, contact_time, friction, wall_friction, steps=20, why_tc="", why_e=""):
    return (
        Param("restitution", restitution, "-", "coefficient of restitution e (particles and walls)" + why_e,
              float, 0.0, 1.0, True),
        Param("contact_time", contact_time, "s", "contact duration t_c (particles and walls)" + why_tc,
              float, 0.0, None, True),
        Param("friction", friction, "-", "particle-particle Coulomb coefficient", float, 0.0, 10.0),
        Param("wall_friction", wall_friction, "-", "particle-wall Coulomb coefficient", float, 0.0, 10.0),
        Param("kt_over_kn", 2.0 / 7.0, "-", "tangential over normal stiffness", float, 0.0, 10.0, True),
        Param("steps_per_contact", steps, "-", "time step dt = contact_time / steps_per_contact", int, 10,
              100000),
    )


def contact_law(v: dict, n_species: int = 1) -> ContactLaw:
    """One law for every pair and wall from the values of :func:`contact_params`."""
    return ContactLaw.uniform(n_species, v["restitution"], v["contact_time"], v["friction"],
                              wall_friction=v["wall_friction"], kt_over_kn=v["kt_over_kn"],
                              rolling_friction=float(v.get("rolling_friction", 0.0)))


def vibration(v: dict) -> Vibration:
    """The sinusoidal vibration of :func:`vibration_params`, starting after ``settle_time`` (:func:`time_params`)."""
    return Vibration(v["frequency"], v["peak_acceleration"], start_time=v["settle_time"])


def vibration_params(frequency, gamma):
    return (
        Param("frequency", frequency, "Hz", "container vibration frequency", float, 0.0, None, True),
        Param("peak_acceleration", gamma, "g", "peak container acceleration Gamma = A (2 pi f)^2 / g",
              float, 0.0, 100.0),
    )


def time_params(settle, shake):
    return (
        Param("settle_time", settle, "s", "time at rest under gravity before the container shakes", float, 0.0),
        Param("shake_time", shake, "s", "shaking time (default duration = settle_time + shake_time)", float, 0.0),
    )


def amplitude(v: dict) -> float:
    """Vibration amplitude A = Gamma g / (2 pi f)^2 (m)."""
    return v["peak_acceleration"] * 9.81 / (2 * math.pi * v["frequency"]) ** 2


def shake_window(history: dict, settle_time: float):
    """Indices of the series samples taken while the container shakes."""
    t = np.asarray(history.get("time", []), float)
    return np.nonzero(t >= settle_time - 1e-12)[0]


def check_fits(what: str, need: float, have: float, name: str):
    if need > have + 1e-12:
        raise ParameterError(f"{what}: needs {need:.4g} m but {name} is {have:.4g} m")


def fill_spheres_in_slabs(lx: float, ly: float, radii_per_slab, fill_packing: float, rng, margin: float = 1e-4):
    """Random non-overlapping spheres in horizontal slabs stacked from the floor of a lx x ly box, one
    slab per array of radii (m): each slab is as tall as its solid volume at ``fill_packing`` needs.
    Returns positions (N,3), slab index (N,), top of the fill (m)."""
    from .builders import random_fill

    pos, slab = [], []
    z0 = margin
    for k, r in enumerate(radii_per_slab):
        r = np.asarray(r, float)
        vol = float(np.sum(4.0 / 3.0 * np.pi * r ** 3))
        rm = float(r.max())
        area = max(lx - 2 * rm, rm) * max(ly - 2 * rm, rm)      # where the centres of the largest can go
        h = max(vol / (area * fill_packing), 2 * rm + 2 * margin)
        for attempt in range(8):                                # taller slab when too full to place
            try:
                p, _ = random_fill((margin, margin, z0), (lx - margin, ly - margin, z0 + h), r,
                                   np.zeros(len(r)), rng)
                break
            except ParameterError:
                if attempt == 7:
                    raise
                h *= 1.3
        pos.append(p)
        slab.append(np.full(len(r), k, np.int32))
        z0 += h
    return np.concatenate(pos), np.concatenate(slab), z0
