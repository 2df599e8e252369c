"""``bed``: the shared benchmark of ../shared/peers (LAMMPS, LIGGGHTS, Yade).

Polydisperse spheres d = 5 mm +- 7.5 % (rho 2500 kg/m^3) on a jittered 7.5 mm simple cubic
lattice (12 x 12 x 78 = 11 232 points at multiples of 7.5 mm, jitter +- 0.4 mm) in a
0.1 x 0.1 m box open at the top, poured under gravity for ``settle_time``, then the floor
(only the floor, as in the peers) shaken vertically at 12.5 Hz with Gamma = 2
(A = 3.18 mm). Linear spring-dashpot, t_c = 2e-4 s and e = 0.6 per pair from m_eff
(the peers fix k_n = 2.07e4 N/m for the mean sphere; per-pair values differ by the
+-22 % mass spread), k_t = 2/7 k_n, mu = 0.5 (particles and walls), dt = 1e-5 s.

``kinetic_energy_at_0.1s`` (0.2, 0.4 s) and ``settled_*`` are the state at exactly that time: the run
records a series sample there (:func:`sample_times`), no interpolation.
"""
from __future__ import annotations

import numpy as np

from taichi_dem.engine.model import Model, Particles, Plane
from taichi_dem.engine.params import Param, ParameterError

from .base import Scene
from .builders import jittered_lattice, uniform_polydisperse
from .containers import contact_law, vibration

PARAMS = (
    Param("box", 0.1, "m", "inner width of the square box (x and y)", float, 0.0, None, True),
    Param("n_x", 12, "-", "lattice points along x and along y", int, 1, 1000),
    Param("n_z", 78, "-", "lattice points along z", int, 1, 10000),
    Param("spacing", 0.0075, "m", "lattice spacing; points at multiples of it", float, 0.0, None, True),
    Param("jitter", 0.0004, "m", "uniform random displacement of each lattice point, per axis", float, 0.0),
    Param("diameter", 0.005, "m", "mean sphere diameter", float, 0.0, None, True),
    Param("spread", 0.075, "-", "relative half-width of the uniform diameter distribution", float, 0.0, 0.9),
    Param("density", 2500.0, "kg/m^3", "particle density", float, 0.0, None, True),
    Param("restitution", 0.6, "-", "coefficient of restitution e (particles and walls)", float, 0.0, 1.0, True),
    Param("contact_time", 2e-4, "s", "contact duration t_c", float, 0.0, None, True),
    Param("friction", 0.5, "-", "particle-particle Coulomb coefficient", float, 0.0, 10.0),
    Param("wall_friction", 0.5, "-", "particle-wall Coulomb coefficient", float, 0.0, 10.0),
    Param("kt_over_kn", 2.0 / 7.0, "-", "tangential over normal stiffness", float, 0.0, 10.0, True),
    Param("dt", 1e-5, "s", "time step", float, 0.0, None, True),
    Param("settle_time", 0.4, "s", "pouring time before the floor shakes", float, 0.0),
    Param("shake_time", 0.2, "s", "shaking time (default duration = settle_time + shake_time)", float, 0.0),
    Param("frequency", 12.5, "Hz", "floor vibration frequency", float, 0.0, None, True),
    Param("peak_acceleration", 2.0, "g", "peak floor acceleration Gamma = A (2 pi f)^2 / g", float, 0.0, 100.0),
)

PRESETS = {
    "quick": dict(n_x=4, n_z=24, box=0.0375, settle_time=0.35, shake_time=0.1),
    "peers": {},
}


def build(v: dict, rng) -> Model:
    s = v["spacing"]
    if v["n_x"] * s + v["diameter"] * (1 + v["spread"]) / 2 + v["jitter"] > v["box"]:
        raise ParameterError(f"bed: {v['n_x']} lattice points at spacing {s:g} m do not fit box={v['box']:g} m")
    if v["diameter"] * (1 + v["spread"]) + 2 * v["jitter"] > s:
        raise ParameterError(f"bed: spacing={s:g} m is smaller than the largest diameter plus jitter "
                             "(particles would be created overlapping)")
    pos = jittered_lattice((v["n_x"], v["n_x"], v["n_z"]), s, (s, s, s), v["jitter"], rng)
    d = uniform_polydisperse(len(pos), v["diameter"], v["spread"], rng)
    parts = Particles(position=pos, radius=d / 2, half_shaft=0.0, density=v["density"], species=0)
    law = contact_law(v)
    L = v["box"]
    planes = [Plane((0, 0, 0), (0, 0, 1), True, "floor"), Plane((0, 0, 0), (1, 0, 0), False, "x0"),
              Plane((L, 0, 0), (-1, 0, 0), False, "x1"), Plane((0, 0, 0), (0, 1, 0), False, "y0"),
              Plane((0, L, 0), (0, -1, 0), False, "y1")]
    vib = vibration(v)
    top = float(pos[:, 2].max()) + v["diameter"]
    return Model(particles=parts, contact=law, dt=v["dt"], planes=planes, vibration=vib,
                 domain=((0, 0, -0.01), (L, L, top)),
                 container={"box": [0, L, 0, L, 0, top]})


def _bulk(s, p, box):
    """Bed top (99th percentile of particle tops, m) and packing fraction between two diameters above
    the floor and two diameters below that top (away from the floor's and surface's layering)."""
    alive = s["alive"]
    z = s["position"][alive, 2]
    radius = p.radius[alive]
    top = float(np.percentile(z + radius, 99))
    d = 2 * float(np.mean(radius))
    lo, hi = 2 * d, top - 2 * d
    packing = float("nan")
    if hi > lo + d:
        sel = (z > lo) & (z < hi)
        packing = float(np.sum(4 / 3 * np.pi * radius[sel] ** 3) / (box ** 2 * (hi - lo)))
    return top, packing


def series(sim, v: dict) -> dict:
    s = sim.read()
    e = sim.energies()
    top, packing = _bulk(s, sim.model.particles, v["box"])
    return dict(kinetic_energy=e["kinetic"] + e["rotational"], bed_top=top, packing_fraction=packing,
                max_overlap=float(s["overlap"].max()))


def observables(sim, v: dict, history: dict) -> dict:
    """Final kinetic energy (J); bed top (m) and packing fraction at the end of the pour (``settled_*``)
    and at the end; kinetic energy at the peers' probe times 0.1, 0.2, 0.4 s where reached. Each is the
    series sample taken exactly at that time (:func:`sample_times`)."""
    s = sim.read()
    e = sim.energies()
    top, packing = _bulk(s, sim.model.particles, v["box"])
    out = dict(kinetic_energy=e["kinetic"] + e["rotational"], bed_top=top, packing_fraction=packing)
    ts = np.asarray(history.get("time", []))
    if len(ts):
        k = _sample_at(ts, v["settle_time"])
        out["settled_bed_top"] = float(history["bed_top"][k])
        out["settled_packing_fraction"] = float(history["packing_fraction"][k])
        for t_probe in PROBE_TIMES:
            if ts[-1] >= t_probe - 0.5 * v["dt"]:
                k = _sample_at(ts, t_probe)
                out[f"kinetic_energy_at_{t_probe:g}s"] = float(history["kinetic_energy"][k])
    return out


PROBE_TIMES = (0.1, 0.2, 0.4)   # s: the peers' kinetic-energy probes (../shared/peers)


def sample_times(v: dict, duration: float | None = None) -> list:
    """The series are recorded exactly at the probe times and at the end of the pour, so that
    ``kinetic_energy_at_0.1s`` is the state at 0.100 s (not the nearest regular sample, 0.099 s)."""
    return [v["settle_time"], *PROBE_TIMES]


def _sample_at(ts, t: float) -> int:
    """Index of the sample taken at time t (s) (the nearest one, for a history recorded without
    :func:`sample_times`)."""
    return int(np.argmin(np.abs(np.asarray(ts) - t)))


SCENE = Scene(name="bed", summary="shared peer benchmark: 11 232 polydisperse spheres poured, then the floor shaken",
              params=PARAMS, presets=PRESETS, build=build, duration=lambda v: v["settle_time"] + v["shake_time"],
              observables=observables, series=series, sample_times=sample_times, thesis="../shared/peers",
              count=lambda v: v["n_x"] * v["n_x"] * v["n_z"])
