"""``cereal_convection``: convection rolls in vibrated mono-sized Mini cereals (thesis §2.4.3, §2.5.2).

Same box and vibration as ``cereal_box`` (0.193 x 0.057 m plexiglass box, all walls shaken
vertically at 12.5 Hz, Gamma = 2), filled with Mini cereals only (rho = 345 kg/m^3) whose diameters
are uniform in 7.2 mm +- 7.5 % (§2.5.2, to avoid crystallisation). A tracer layer at mid-height is
tagged (``tag`` = 1; the "white" particles of Fig 2.7 and 2.16): the particles whose fill position puts
them in the middle ``tracer_fraction`` of the bed mass. Presets ``Conv9`` ... ``Conv19`` take e,
mu_particle and mu_wall of Table 2.5; the thesis' longest time-to-surface is 110 s, the presets shake
for 160 s (the experimental time-to-surface of §2.4.3).

Chosen values the thesis does not give (all parameters):
* ``total_mass`` = 0.38 kg (~5600 Mini): §2.4.3 vibrates the Minis "following the same conditions as
  for size segregation tests", whose bed is 0.38 kg.
* ``tracer_fraction`` = 0.125 of the mass (one of eight equal-mass layers, ~3 diameters thick).
* ``contact_time`` = 5e-5 s and ``steps_per_contact`` = 20, as in ``cereal_box`` (see there).
* Regions for the flow direction (``analysis.convection.convection_direction``): ``wall_band`` =
  10.8 mm (1.5 mean diameters: the particles touching a wall) and ``corner_exclusion`` = 20 mm.

Series: ``bed_height`` (m above the floor), ``tracer_at_surface`` (1 once a tracer particle's top is
within two mean radii of the surface, the criterion of ``analysis.convection.tracer_time_to_surface``),
``tracer_depth`` (surface minus the highest tracer top, m) and the convective drift at the large walls
far from the corners, at the short walls and at the centre (``*_vz``, m/s): displacements relative to
the floor between two samples over the time between them, so the vibration itself cancels (the sum
telescopes over the run). Observables: ``time_to_surface`` (s of shaking; nan with
``time_to_surface_lower_bound`` when no tracer reached the surface), the time-averaged drifts and the
Table 2.5 labels (``large_wall_direction``: DW / UW / -, ``|v| < convection_eps``).
"""
from __future__ import annotations

import weakref

import numpy as np

from taichi_dem.analysis.convection import convection_direction, tracer_time_to_surface
from taichi_dem.analysis.segregation import bed_height
from taichi_dem.engine.model import Model, Particles
from taichi_dem.engine.params import Param, ParameterError

from .base import Scene
from .builders import uniform_polydisperse
from .containers import (CEREAL_BOX, box_params, contact_law, contact_params, fill_spheres_in_slabs,
                         floor_height, shake_window, time_params, vibrated_box, vibration_params)

PARAMS = (
    *box_params(*CEREAL_BOX),
    Param("diameter", 0.0072, "m", "mean Mini diameter", float, 0.0, None, True),
    Param("spread", 0.075, "-", "relative half-width of the uniform diameter distribution (§2.5.2)", float, 0.0, 0.9),
    Param("density", 345.0, "kg/m^3", "Mini density (Table 2.1)", float, 0.0, None, True),
    Param("total_mass", 0.38, "kg", "mass of cereals (chosen: that of the segregation tests)", float, 0.0, None, True),
    Param("tracer_fraction", 0.125, "-", "mass share of the tracer layer at mid-height (chosen)", float, 0.0, 1.0,
          True),
    Param("fill_packing", 0.2, "-", "solid fraction of the loose random fill (chosen)", float, 0.01, 0.5),
    *contact_params(0.1, 5e-5, 0.15, 0.15, why_tc=" (not in the thesis: chosen, see cereal_box)"),
    *vibration_params(12.5, 2.0),
    *time_params(1.0, 160.0),
    Param("wall_band", 0.0108, "m", "distance to a wall within which a particle is 'at the wall'", float, 0.0,
          None, True),
    Param("corner_exclusion", 0.02, "m", "distance from the other walls that keeps a wall region off the corners",
          float, 0.0, None, True),
    Param("convection_eps", 1e-4, "m/s", "mean drift below which a region shows no flow ('-')", float, 0.0),
)

# Table 2.5: (e, mu_particle, mu_wall); time-to-surface (s) and flow at the large walls in the thesis
TABLE_2_5 = {
    "Conv9": (0.1, 0.75, 0.75), "Conv17": (0.1, 0.25, 0.25), "Conv13": (0.1, 0.15, 0.15),
    "Conv14": (0.1, 0.15, 0.75), "Conv15": (0.1, 0.75, 0.15), "Conv16": (0.1, 0.15, 0.01),
    "Conv18": (0.1, 0.15, 0.05), "Conv19": (0.6, 0.15, 0.15),
}
THESIS_RESULTS = {"Conv9": (7.2, "DW"), "Conv17": (60, "-"), "Conv13": (72, "-"), "Conv14": (12, "DW"),
                  "Conv15": (41, "UW"), "Conv16": (49, "UW"), "Conv18": (110, "mildly UW"), "Conv19": (92, "-")}

PRESETS = {
    "quick": dict(box_x=0.05, box_y=0.03, total_mass=0.015, fill_packing=0.25, contact_time=2e-4,
                  steps_per_contact=10, settle_time=0.3, shake_time=0.2, wall_band=0.006, corner_exclusion=0.008),
    **{name: dict(restitution=e, friction=mp, wall_friction=mw) for name, (e, mp, mw) in TABLE_2_5.items()},
}


def build(v: dict, rng) -> Model:
    dmax = v["diameter"] * (1 + v["spread"])
    if dmax * 1.05 > min(v["box_x"], v["box_y"]):
        raise ParameterError("cereal_convection: the box is narrower than a particle")
    m_mean = v["density"] * np.pi * v["diameter"] ** 3 / 6 * (1 + v["spread"] ** 2)   # <d^3> of the uniform law
    n = max(2, int(round(v["total_mass"] / m_mean)))
    d = uniform_polydisperse(n, v["diameter"], v["spread"], rng)
    pos, _, top = fill_spheres_in_slabs(v["box_x"], v["box_y"], [d / 2], v["fill_packing"], rng)
    mass = v["density"] * np.pi * d ** 3 / 6
    order = np.argsort(pos[:, 2], kind="stable")
    c = (np.cumsum(mass[order]) - 0.5 * mass[order]) / mass.sum()
    tag = np.zeros(n, np.int32)
    tag[order[np.abs(c - 0.5) <= 0.5 * v["tracer_fraction"]]] = 1
    if not tag.any():
        tag[order[n // 2]] = 1
    parts = Particles(position=pos, radius=d / 2, half_shaft=0.0, density=v["density"], species=0, tag=tag)
    return vibrated_box(parts, contact_law(v), v, max(top, v["box_z"]) + 0.01)


_previous = weakref.WeakKeyDictionary()   # sim -> (time, heights above the floor) of the last sample


def series(sim, v: dict) -> dict:
    s = sim.read()
    p = sim.model.particles
    x = s["position"]
    fz = floor_height(s)
    z = x[:, 2]
    surface = bed_height(z, p.radius)
    at = tracer_time_to_surface([sim.time], z[None], p.tag, 1, p.radius, surface=[surface])
    tr = p.tag == 1
    out = dict(bed_height=surface - fz, tracer_at_surface=float(np.isfinite(at)),
               tracer_depth=float(surface - np.max(z[tr] + p.radius[tr])))
    rel = z - fz
    prev = _previous.get(sim)
    _previous[sim] = (sim.time, rel.copy())
    drift = dict(large_walls_vz=float("nan"), short_walls_vz=float("nan"), centre_vz=float("nan"))
    if prev is not None and sim.time > prev[0] and prev[0] >= v["settle_time"] - 1e-9:
        vel = np.zeros_like(x)
        vel[:, 2] = (rel - prev[1]) / (sim.time - prev[0])
        cd = convection_direction(x, vel, (0, v["box_x"], 0, v["box_y"]), v["wall_band"], v["corner_exclusion"])
        drift = dict(large_walls_vz=cd["large_walls"], short_walls_vz=cd["short_walls"], centre_vz=cd["centre"])
    out.update(drift)
    return out


def _label(x, eps):
    if not np.isfinite(x):
        return "n/a"
    return "UW" if x > eps else ("DW" if x < -eps else "-")


def observables(sim, v: dict, history: dict) -> dict:
    s = sim.read()
    p = sim.model.particles
    out = dict(n_particles_tracer=int(np.sum(p.tag == 1)),
               bed_height=bed_height(s["position"][:, 2], p.radius, floor_z=floor_height(s)))
    t = np.asarray(history.get("time", []), float)
    idx = shake_window(history, v["settle_time"])
    hit = [k for k in idx if history["tracer_at_surface"][k] > 0.5]
    if hit:
        out["time_to_surface"] = float(t[hit[0]] - v["settle_time"])
    else:
        out["time_to_surface"] = float("nan")
        out["time_to_surface_lower_bound"] = float(max(sim.time - v["settle_time"], 0.0))
    for region, name in (("large_walls", "large_wall"), ("short_walls", "short_wall"), ("centre", "centre")):
        vals = np.asarray([history[f"{region}_vz"][k] for k in idx], float) if len(idx) else np.array([])
        dts = np.diff(t[idx]) if len(idx) > 1 else np.array([])
        vals = vals[1:] if len(vals) > 1 else np.array([])
        ok = np.isfinite(vals)
        mean = float(np.sum(vals[ok] * dts[ok]) / np.sum(dts[ok])) if ok.any() else float("nan")
        out[f"{region}_vz"] = mean
        out[f"{name}_direction"] = _label(mean, v["convection_eps"])
    return out


SCENE = Scene(name="cereal_convection",
              summary="mono-sized Mini cereals with a mid-height tracer layer in the vibrated cereal box: convection",
              params=PARAMS, presets=PRESETS, build=build, duration=lambda v: v["settle_time"] + v["shake_time"],
              observables=observables, series=series, thesis="§2.4.3, §2.5.2, Table 2.5")
