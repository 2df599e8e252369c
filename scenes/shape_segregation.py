"""``shape_segregation``: segregation by shape of rods and spheres vibrated in a cylinder (thesis §4.3-4.5).

Set-up: vertical cylinder of inner diameter 50 mm with a flat floor, open at the top. Two species, the
"longer" (species 0) and the "shorter" particle (species 1), each a spherocylinder of diameter D and
total length L (L = D: a sphere). Particles are generated without overlap, with random orientations,
uniformly in a loose region inside the cylinder above the floor, and fall in (§4.5.2); after
``settle_time`` the container is shaken vertically.

Presets:
* ``IsoSim4`` ... ``IsoSim10`` (Table 4.1, §4.3): 135 rods (D, elongation phi = (L - D)/D of Table
  4.1, all iso-volume with the sphere) + 135 spheres of 6.5 mm, rho 450 kg/m^3, 50 Hz, Gamma 5,
  mu 0.75 (particles and walls), e 0.6 (chosen, below); "the bottom wall is vibrated" (§4.3):
  ``sidewall_moves`` = false.
  They shake for 800 s, so that VSR is averaged over 600-800 s (eq 4.2).
* ``SHS1`` ... ``SHS9`` (Tables 4.2-4.3) and ``SHS10`` ... ``SHS13`` (Tables 4.4-4.5): glass,
  rho 2500 kg/m^3, 25 Hz, A = 1.99 mm (Gamma = 5), e 0.95, mu 0.95, t_c 2e-5 s; the whole cylinder
  is shaken (the experiments' set-up). They shake for 21 min; VSR is averaged over 19-21 min ("2 min
  around 20 min", Fig 4.8). ``SCyl3.5`` is taken as D = 3.5 mm (its name and the iso-volume condition
  with Sph6, 113.1 mm^3, agree; Table 4.4 prints 3.4 mm, which would be 5 % lighter).

Chosen values the thesis does not give (all parameters):
* Particle counts of the glass mixtures (``n_long``, ``n_short``): equal solid volume of the two
  species (the mixtures are "prepared in two separate halves"), 30.5 cm^3 in all = 270 Sph6, so the
  iso-volume mixtures SHS1-3 and SHS10-13 have 135 + 135 particles as the simulations of §4.3.
* ``restitution`` = 0.6 for the iso-volume sets (the scene's default; the glass presets set 0.95): §4.3
  gives only mu and the density, 450 kg/m^3, which is that of a food particle, not of glass; 0.6 is the
  thesis' own estimate for its cereals (§2.4.4, Fig 2.10: "about 0.6"). It decides the outcome (README,
  validation runs, t_c 2e-4 s): with 0.6 the short rods of IsoSim9 rise (VSR 1.42 over 40-80 s) and the
  long rods of IsoSim4 first rise, then sink (VSR 1.12 over the first 10 s, 0.69 over 50-100 s), as in
  the inset of Fig 4.2; with the glass value 0.95 (until 2026-12-13) the long rods sink less (0.91) and
  the short ones sink too (IsoSim9 0.94, IsoSim10 1.00 over 120-240 s).
* ``contact_time`` = 2e-5 s for the iso-volume sets too: the chapter's value (§4.5.2). §4.4, on the
  same vibration, checked three runs by "decreasing ten times the time-step from 6e-4 to 6e-5" s
  without a change of the segregation boundaries: values that cannot be time steps with t_c = 2e-5 s,
  so §4.3-4.4 probably ran softer contacts; our validation runs' t_c = 2e-4 s lies within that range
  (README).
* ``fill_packing`` = 0.15: solid fraction of the loose region the particles are generated in.
* ``fill_layers`` = 0 (automatic): the loose region is generated in horizontal slabs at least twice the
  longest particle high (5 for IsoSim4, 9 for IsoSim10), each with an equal share of both species, so the
  mixture starts "homogeneous" (§4.3) in height too. One random fill of the whole region (the generator
  until 2026-12-13, ``fill_layers=1``) starts the two species' centres of mass a few percent apart by
  chance (VSR 1 +- 0.07 for 135 + 135), and the fall keeps most of that: our first IsoSim10 runs started
  at VSR 1.057 and stayed there.
* ``steps_per_contact`` = 20 (dt = 1e-6 s).

Series: ``vsr`` (eq 4.1 with the longer particles in the numerator, heights above the floor;
``analysis.segregation.vsr``), ``top_half_long_fraction`` (number fraction of the longer particles in
the top half, Fig 4.7), ``mean_angle_long`` / ``mean_angle_short`` (deg, rods only), ``bed_height``.
Observables: the same at the end, ``vsr_mean`` (eq 4.2 over [``vsr_t0``, ``vsr_t1``], or over the second
half of the shaking when the run is shorter; the window is reported), ``initial_vsr`` and
``segregation`` ("long_bottom" VSR < 0.9, "long_top" VSR > 1.1, else "mixed", §4.4).
"""
from __future__ import annotations

import math

import numpy as np

from taichi_dem.analysis.rods import mean_angle_with_horizontal, rod_axis_from_quaternion
from taichi_dem.analysis.segregation import bed_height, top_half_number_fraction, vsr, vsr_time_average
from taichi_dem.engine.model import Cylinder, Model, Particles, Plane
from taichi_dem.engine.params import Param, ParameterError

from .base import Scene
from .builders import random_fill
from .containers import (contact_law, contact_params, floor_height, shake_window, steps_dt, time_params, vibration,
                         vibration_params)

PARAMS = (
    Param("cylinder_diameter", 0.05, "m", "inner diameter of the cylinder", float, 0.0, None, True),
    Param("long_diameter", 0.004, "m", "diameter D of the longer particle (species 0)", float, 0.0, None, True),
    Param("long_length", 0.004 * 3.194, "m", "total length L of the longer particle (L = D: sphere)", float, 0.0,
          None, True),
    Param("short_diameter", 0.0065, "m", "diameter D of the shorter particle (species 1)", float, 0.0, None, True),
    Param("short_length", 0.0065, "m", "total length L of the shorter particle (L = D: sphere)", float, 0.0, None,
          True),
    Param("n_long", 135, "-", "number of longer particles", int, 1, 1000000),
    Param("n_short", 135, "-", "number of shorter particles", int, 1, 1000000),
    Param("density", 450.0, "kg/m^3", "particle density (both species)", float, 0.0, None, True),
    Param("fill_packing", 0.15, "-", "solid fraction of the loose region the particles start in (chosen)",
          float, 0.01, 0.5),
    Param("fill_layers", 0, "-", "horizontal slabs of the loose region, each generated with its share of both "
          "species (a mixture homogeneous in height, §4.3); 0: as many as are twice the longest particle high",
          int, 0, 10000),
    *contact_params(0.6, 2e-5, 0.75, 0.75, why_tc=" (§4.5.2)",
                    why_e=" (chosen: the cereals' value of Fig 2.10 for the rho 450 sets; glass presets "
                          "0.95, §4.5.2)"),
    *vibration_params(50.0, 5.0),
    Param("sidewall_moves", False, "-", "the cylinder wall shakes with the floor (false: the floor only)", bool),
    *time_params(0.3, 800.0),
    Param("vsr_t0", 600.0, "s", "start of the VSR time average, s of shaking (eq 4.2)", float, 0.0),
    Param("vsr_t1", 800.0, "s", "end of the VSR time average, s of shaking (eq 4.2)", float, 0.0),
)

# Table 4.1: rod diameter (m), elongation phi = (L - D) / D; each with 6.5 mm iso-volume spheres
TABLE_4_1 = {"IsoSim4": (0.004, 2.194), "IsoSim5": (0.00425, 1.718), "IsoSim6": (0.00445, 1.414),
             "IsoSim7": (0.00475, 1.042), "IsoSim8": (0.00494, 0.850), "IsoSim9": (0.0055, 0.434),
             "IsoSim10": (0.006, 0.181)}

# Tables 4.2 and 4.4: (D, L) in m
GLASS = {"Sph6": (0.006, 0.006), "SCyl5": (0.005, 0.00743), "SCyl4": (0.004, 0.0103), "Sph8": (0.008, 0.008),
         "Sph5": (0.005, 0.005), "Sph4": (0.004, 0.004), "SCyl5.54": (0.00554, 0.00654),
         "SCyl4.42": (0.00442, 0.00884), "SCyl3.5": (0.0035, 0.01292), "SCyl3": (0.003, 0.017)}

# Tables 4.3 and 4.5: (longer, shorter)
MIXTURES = {"SHS1": ("SCyl5", "Sph6"), "SHS2": ("SCyl4", "Sph6"), "SHS3": ("SCyl4", "SCyl5"),
            "SHS4": ("SCyl4", "Sph4"), "SHS5": ("SCyl5", "Sph5"), "SHS6": ("SCyl4", "Sph5"),
            "SHS7": ("Sph6", "Sph4"), "SHS8": ("SCyl4", "Sph8"), "SHS9": ("Sph8", "SCyl5"),
            "SHS10": ("SCyl5.54", "Sph6"), "SHS11": ("SCyl4.42", "Sph6"), "SHS12": ("SCyl3.5", "Sph6"),
            "SHS13": ("SCyl3", "Sph6")}


def particle_volume(D, L):
    return math.pi * D ** 2 * (L - D) / 4 + math.pi * D ** 3 / 6


GLASS_SOLID_VOLUME = 270 * particle_volume(0.006, 0.006)   # m^3, chosen (see the docstring)


def _glass_preset(longer, shorter):
    (dl, ll), (ds, ls) = GLASS[longer], GLASS[shorter]
    half = GLASS_SOLID_VOLUME / 2
    return dict(long_diameter=dl, long_length=ll, short_diameter=ds, short_length=ls,
                n_long=int(round(half / particle_volume(dl, ll))), n_short=int(round(half / particle_volume(ds, ls))),
                density=2500.0, restitution=0.95, friction=0.95, wall_friction=0.95, contact_time=2e-5,
                frequency=25.0, peak_acceleration=5.0, sidewall_moves=True, shake_time=1260.0,
                vsr_t0=1140.0, vsr_t1=1260.0)


PRESETS = {
    # 25 + 25 particles of IsoSim4's shapes, softer contacts, 0.12 s at rest then 0.15 s (7 cycles)
    "quick": dict(n_long=25, n_short=25, contact_time=1.5e-4, steps_per_contact=10, settle_time=0.12,
                  shake_time=0.15, vsr_t0=0.05, vsr_t1=0.15),
    **{name: dict(long_diameter=D, long_length=D * (1 + phi)) for name, (D, phi) in TABLE_4_1.items()},
    **{name: _glass_preset(a, b) for name, (a, b) in MIXTURES.items()},
}


def fill_layer_count(v: dict, fill_height: float) -> int:
    """Horizontal slabs the loose fill is generated in: ``fill_layers``, or with 0 as many as are at
    least twice as high as the longest particle (at least one)."""
    if v["fill_layers"] > 0:
        return int(v["fill_layers"])
    longest = max(v["long_length"], v["long_diameter"], v["short_length"], v["short_diameter"])
    return max(1, int(fill_height // (2 * longest)))


def _stratified_fill(R, z0, h, layers, radius, half, species, rng, inside):
    """Random non-overlapping fill of the cylinder between z0 and z0 + h in ``layers`` equal slabs, each
    holding an equal share (to one particle) of every species, so that the mixture starts homogeneous in
    height: the heights of the centres of mass of the two species then differ by ~1/layers of what one
    random fill of the whole region gives (VSR 1 +- 0.07 for 135 + 135 particles in one region). One slab
    is one random fill of the whole region."""
    if layers == 1:
        return random_fill((-R, -R, z0), (R, R, z0 + h), radius, half, rng, inside=inside)
    n = len(radius)
    slab = np.empty(n, np.int64)
    for k in np.unique(species):
        idx = rng.permutation(np.nonzero(species == k)[0])
        slab[idx] = np.arange(len(idx)) * layers // len(idx)
    pos, q = np.zeros((n, 3)), np.zeros((n, 4))
    dz = h / layers
    for j in range(layers):
        m = np.nonzero(slab == j)[0]
        if len(m):
            pos[m], q[m] = random_fill((-R, -R, z0 + j * dz), (R, R, z0 + (j + 1) * dz), radius[m], half[m], rng,
                                       inside=inside)
    return pos, q


def build(v: dict, rng) -> Model:
    R = v["cylinder_diameter"] / 2
    specs = [(v["long_diameter"], v["long_length"], v["n_long"]),
             (v["short_diameter"], v["short_length"], v["n_short"])]
    for which, (D, L, _) in zip(("long", "short"), specs):
        if L < D * (1 - 1e-9):
            raise ParameterError(f"shape_segregation: {which}_length={L:g} m is shorter than {which}_diameter={D:g} m")
        if L >= 2 * R:
            raise ParameterError(f"shape_segregation: the {which} particle (L {L:g} m) does not fit the cylinder")
    radius = np.concatenate([np.full(n, D / 2) for D, _, n in specs])
    half = np.concatenate([np.full(n, max(L - D, 0.0) / 2) for D, L, n in specs])
    species = np.concatenate([np.full(n, k, np.int32) for k, (_, _, n) in enumerate(specs)])
    solid = sum(n * particle_volume(D, max(L, D)) for D, L, n in specs)
    h = solid / (math.pi * R ** 2 * v["fill_packing"])
    margin = 1e-4

    def inside(points, r):
        return bool(np.all(np.hypot(points[:, 0], points[:, 1]) + r <= R - margin))

    layers = fill_layer_count(v, h)
    for attempt in range(8):
        try:
            pos, q = _stratified_fill(R, margin, h, layers, radius, half, species, rng, inside)
            break
        except ParameterError:
            if attempt == 7:
                raise
            h *= 1.3
    parts = Particles(position=pos, radius=radius, half_shaft=half, density=v["density"], species=species,
                      orientation=q)
    law = contact_law(v, 2)
    vib = vibration(v)
    top = h + 2 * margin + 0.02
    return Model(particles=parts, contact=law, dt=steps_dt(v), planes=[Plane((0, 0, 0), (0, 0, 1), True, "floor")],
                 cylinder=Cylinder((0.0, 0.0), R, bool(v["sidewall_moves"]), "cylinder"), vibration=vib,
                 domain=((-R, -R, -0.01), (R, R, top)),
                 container={"cylinder": {"centre": [0.0, 0.0], "radius": R, "zmin": 0.0, "zmax": top}})


def series(sim, v: dict) -> dict:
    s = sim.read()
    p = sim.model.particles
    z = s["position"][:, 2] - floor_height(s)
    is_long = p.species == 0
    out = dict(vsr=float(vsr(z, is_long)),
               top_half_long_fraction=top_half_number_fraction(z, is_long, radius=p.radius),
               bed_height=bed_height(z, p.radius))
    ax = rod_axis_from_quaternion(s["orientation"])
    for name, sel in (("long", is_long), ("short", ~is_long)):
        if np.any(p.half_shaft[sel] > 0):
            out[f"mean_angle_{name}"] = float(mean_angle_with_horizontal(ax[sel]))
    return out


def observables(sim, v: dict, history: dict) -> dict:
    out = series(sim, v)
    out["n_long"], out["n_short"] = int(v["n_long"]), int(v["n_short"])
    idx = shake_window(history, v["settle_time"])
    if len(idx):
        t = np.asarray(history["time"], float)[idx] - v["settle_time"]
        vals = np.asarray(history["vsr"], float)[idx]
        out["initial_vsr"] = float(vals[0])
        t0, t1 = v["vsr_t0"], v["vsr_t1"]
        tol = 0.5 * float(np.median(np.diff(t))) if len(t) > 1 else 0.0    # the samples fall on steps
        if t0 >= t[0] - tol and t1 <= t[-1] + tol:
            t0, t1 = max(t0, float(t[0])), min(t1, float(t[-1]))
        else:
            t0, t1 = float(t[-1]) / 2, float(t[-1])
        if t1 > t0 and len(t) > 1:
            out["vsr_mean"] = vsr_time_average(t, vals, t0, t1)
            out["vsr_window"] = [float(t0), float(t1)]
    ref = out.get("vsr_mean", out["vsr"])
    out["segregation"] = "long_bottom" if ref < 0.9 else ("long_top" if ref > 1.1 else "mixed")
    return out


def _duration(v):
    if not v["vsr_t0"] < v["vsr_t1"]:
        raise ParameterError(f"vsr_t0={v['vsr_t0']:g} s must be below vsr_t1={v['vsr_t1']:g} s")
    return v["settle_time"] + v["shake_time"]


SCENE = Scene(name="shape_segregation",
              summary="rods and spheres vibrated in a 50 mm cylinder: segregation by shape (VSR, eq 4.1-4.2)",
              params=PARAMS, presets=PRESETS, build=build, duration=_duration, observables=observables,
              series=series, thesis="§4.3-4.5, Tables 4.1-4.5")
