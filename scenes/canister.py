"""The vending-machine canister of thesis ch. 5 (§5.3-5.5, Tables 5.1-5.3): glass beads dosed out of
a canister by a rotating helical coil in its throat, over an 8 mm weir.

The run (§5.5.2): beads of the glass mixture of Table 5.1 are generated uniformly along the canister
with its exit closed and settle for ``settle_time``; then dose after dose, each 2.24 s at 90 rpm
(3.36 turns) and 0.32 s at rest, until a dose brings out less than ``stop_fraction`` of the largest
(or ``max_doses``). Beads that pass the weir fall into a sink (past the weir, or below the canister) and
are taken out at once (time, place and mass recorded: ``/particles/left_time``). Everything runs in
the generic loop, so a run is checkpointed and resumes like any other.

Geometry: :mod:`scenes.canister_geometry` (the reconstruction of Fig 5.1, every dimension a
parameter). Walls: the two flat side walls are analytic planes; the rest of the body, the throat,
the outlet tube and the weir are one triangle mesh (``--set geometry=PATH.stl`` replaces it by a
user's own); the exit gate (closed while filling) a second mesh; the screw's insert (screws 1-4,
Table 5.3) a third, static ("a rotation of the internal cylinder together with the coil" is the
thesis' proposal, §5.5.4, so in its canister it did not turn); the coil is the analytic helix.

Contact values: chapter 5 gives none; the defaults are the thesis' DEM values for glass (§4.5.2:
e 0.95, mu 0.95, t_c 2e-5 s). Density 2500 kg/m^3 (glass of §4.3). Unknowns of the thesis with our
choice: coil radius 10 mm and wire radius 1 mm (the coil's outside, 11 mm, leaves 0.5 mm to the
23 mm throat: no bead of the mix (r >= 0.75 mm) gets between), the insert profiles, the handedness
(the coil conveys toward the outlet at rpm > 0), the shoulders' foot (H_S read as its height above
the throat), the outlet's sink region.
"""
from __future__ import annotations

import math

import numpy as np

from taichi_dem.analysis.coil import blocking_angle_deg
from taichi_dem.analysis.discharge import fifo_rank_correlation
from taichi_dem.analysis.dosing import (average_dose, cycle_interval_masses, cycle_windows, dose_masses, dose_masses_by_species,
                             npm)
from taichi_dem.engine.contact import stiffness_factor
from taichi_dem.engine.diagnostics import MAX_STEP_FRACTION
from taichi_dem.engine.model import G, Model, Particles, Plane
from taichi_dem.engine.moving_walls import Coil, Mesh, Rotation, Sink
from taichi_dem.engine.params import Param, ParameterError
from taichi_dem.engine.walls import MeshError, helix_frame_np, helix_points_np, load_stl

from .angle_of_repose import MIX_NUMBER_FRACTIONS, MIX_RADII
from .base import Scene
from .builders import counts_by_number_fraction, random_fill, tags_by_height_layers
from .canister_geometry import body_mesh, body_profile, converging_top, free_half_depth, insert_mesh, outline_segments
from .containers import contact_law, contact_params, steps_dt

TURNS_PER_DOSE = 3.36            # 2.24 s at 90 rpm (§5.3.1, §5.5.2)
N_PITCH_BINS = 15                # Fig 5.13: the density along the coil, one value a pitch

PARAMS = (
    Param("length", 0.220, "m", "canister length (Table 5.2)", float, 0.05, 2.0),
    Param("height", 0.182, "m", "canister height (Table 5.2)", float, 0.05, 2.0),
    Param("depth", 0.023, "m", "distance of the flat side walls: 23 mm in simulation (§5.5.2), 48 mm real "
          "(Table 5.2; deeper than the throat: converging walls down to it)", float, 0.005, 0.5),
    Param("side_wall_angle", 10.0, "deg", "converging walls' angle from the vertical, from the side walls down to "
          "the throat, when depth > the throat's diameter (§5.5.2: the real sidewalls \"converge to the throat "
          "with a 10° angle\")", float, 1.0, 60.0),
    Param("throat_radius", 0.0115, "m", "throat and outlet radius (Table 5.2: diameter 23 mm)", float, 0.002, 0.2),
    Param("throat_length", 0.124, "m", "throat length L_T (Table 5.2)", float, 0.01, 2.0),
    Param("outlet_length", 0.017, "m", "outlet cylinder length L_OC (Table 5.2)", float, 0.001, 0.5),
    Param("weir_height", 0.008, "m", "weir height at the outlet's exit (Table 5.2)", float, 0.0, 0.5),
    Param("shoulder_angle", 50.0, "deg", "shoulders' slope from the horizontal (§5.3.1)", float, 10.0, 89.0),
    Param("shoulder_foot", 0.015, "m", "H_S: height of the shoulders' foot above the throat's top (Table 5.2; "
          "where it is measured is our reading)", float, 0.0, 0.5),
    Param("geometry", "", "-", "STL file of the canister body (empty: the built-in reconstruction)", str),
    Param("screw", 1, "-", "dosing screw (Table 5.3, Fig 5.2): 1 cylinder, 2 cylinder + cone, 3 linear-volume "
          "insert, 4 cone only", int, 1, 4),
    Param("pitch", 0.0095, "m", "coil pitch P (§5.3.1)", float, 0.001, 0.1),
    Param("coil_length", 0.134, "m", "coil length L (Table 5.2: dosing auger 134 mm, the whole throat, §5.5.2)",
          float, 0.01, 2.0),
    Param("coil_radius", 0.010, "m", "coil radius CR, axis to wire centre (not in the thesis: chosen)", float,
          0.001, 0.2),
    Param("wire_radius", 0.001, "m", "wire radius WR (not in the thesis: chosen)", float, 0.0001, 0.05),
    Param("handed", -1, "-", "helix handedness (+1 right, -1 left); -1 conveys toward the outlet at rpm > 0", int,
          -1, 1),
    Param("cylinder_length", 0.027, "m", "full cylinder at the back of screws 1-3 (§5.3.1)", float, 0.0, 1.0),
    Param("cone_radius_front", 0.001, "m", "radius of the conical insert at the throat's end (screws 2, 4; "
          "chosen)", float, 0.0, 0.2),
    Param("rpm", 90.0, "1/min", "coil speed during a dose (§5.5.2)", float, 0.0, 1000.0),
    Param("dose_time", 2.24, "s", "turning time of a dose (§5.5.2)", float, 0.0, 100.0, True),
    Param("rest_time", 0.32, "s", "rest after a dose (§5.5.2; 5 s in the experiments)", float, 0.0, 100.0),
    Param("max_doses", 40, "-", "doses at most", int, 1, 10000),
    Param("stop_fraction", 0.02, "-", "the run ends after a dose below this fraction of the largest dose", float,
          0.0, 1.0),
    Param("dose_tolerance", 0.1, "-", "relative tolerance of the average dose of eq 5.1 (not in the thesis)", float,
          0.001, 0.99),
    Param("fill_mass", 0.479, "kg", "mass of beads (Table 5.3: Sim.DosG11 479 g)", float, 0.0, 100.0, True),
    Param("density", 2500.0, "kg/m^3", "glass density (§4.3)", float, 100.0, 20000.0),
    Param("size_scale", 1.0, "-", "factor on the radii of Table 5.1", float, 0.1, 10.0),
    Param("fill_packing", 0.3, "-", "solid fraction of the loose random fill (chosen; 0.34 in DosG12-14, whose "
          "548 g do not fit the 23 mm canister below 0.31)", float, 0.01, 0.55),
    Param("settle_time", 1.28, "s", "settling with the exit closed before the first dose", float, 0.0, 100.0),
    Param("n_layers", 6, "-", "tags of equal mass by initial height (Fig 5.9's colours)", int, 1, 100),
    *contact_params(0.95, 2e-5, 0.95, 0.95, steps=10, why_tc=" (§4.5.2, glass)", why_e=" (§4.5.2, glass)"),
    Param("coil_friction", 0.2, "-", "bead-wire Coulomb coefficient (chapter 5 gives none): chosen just below tan(a/2) "
          "= 0.21, a the nip angle of the smallest bead between the coil's crest and a side wall; the rigid, driven "
          "coil still catches a bead there now and then (docs/canister.md)", float, 0.0, 10.0),
    Param("coil_yield_overlap", 0.25, "-", "the wire gives way (its normal force stops growing) at the force that "
          "presses the mix's smallest bead into a wall by this fraction of its radius: where the rigid, driven coil "
          "would squeeze beads against a side wall or an insert without limit, a real one bends or a bead breaks "
          "(chosen: twice the 99.9th percentile of the bead-bead overlaps while a 100 g fill doses at t_c 5e-4 s, "
          "0.12; docs/canister.md)", float, 0.01, 10.0),
)

PRESETS = {
    # a few hundred beads, softened contacts, two short doses: seconds, for the tests
    "quick": dict(fill_mass=0.006, contact_time=5e-4, settle_time=0.16, dose_time=0.56, rest_time=0.24,
                  max_doses=2, stop_fraction=0.0),
    "DosG11": dict(screw=1, fill_mass=0.479),
    # 548 g at the loose packing of 0.3 would need 731 cm^3 above the throat of the 23 mm canister, which
    # holds 708 cm^3: these fills are generated at 0.34
    "DosG12": dict(screw=2, fill_mass=0.548, fill_packing=0.34),
    "DosG13": dict(screw=4, fill_mass=0.547, fill_packing=0.34),
    "DosG14": dict(screw=3, fill_mass=0.548, fill_packing=0.34),   # screw 3, simulated here (the thesis: experiments only)
    # §5.6's "true canister geometry": DosG11 in the real 48 mm depth, side walls converging at 10 degrees
    "DosG11_48mm": dict(screw=1, fill_mass=0.479, depth=0.048),
}


def geometry(v: dict) -> dict:
    """The dimensions :mod:`scenes.canister_geometry` takes (m, deg)."""
    keys = ("length", "height", "depth", "side_wall_angle", "throat_radius", "throat_length", "outlet_length", "weir_height",
            "shoulder_angle", "shoulder_foot", "coil_radius", "wire_radius", "cylinder_length", "cone_radius_front")
    return {k: v[k] for k in keys}


def check(v: dict):
    """Refuse a canister that cannot be built, with one line."""
    R = v["throat_radius"]
    if v["handed"] not in (1, -1):
        raise ParameterError(f"canister: handed={v['handed']} must be +1 (right-handed coil) or -1 (left-handed)")
    if v["coil_radius"] + v["wire_radius"] >= R:
        raise ParameterError(f"canister: the coil (radius {v['coil_radius']:g} + wire {v['wire_radius']:g} m) does "
                             f"not fit the throat of radius {R:g} m")
    if v["pitch"] <= 2 * v["wire_radius"]:
        raise ParameterError(f"canister: pitch {v['pitch']:g} m is not above the wire diameter "
                             f"{2 * v['wire_radius']:g} m")
    if v["coil_length"] > v["throat_length"] + v["outlet_length"]:
        raise ParameterError(f"canister: coil_length {v['coil_length']:g} m reaches past the outlet's exit at "
                             f"{v['throat_length'] + v['outlet_length']:g} m")
    if v["depth"] < 2 * R - 1e-12:
        raise ParameterError(f"canister: depth {v['depth']:g} m is narrower than the throat ({2 * R:g} m)")
    if v["length"] < v["throat_length"]:
        raise ParameterError("canister: length is shorter than the throat")
    if v["weir_height"] >= 2 * R:
        raise ParameterError(f"canister: weir_height {v['weir_height']:g} m closes the outlet (diameter {2 * R:g} m)")
    if v["cylinder_length"] > v["throat_length"]:
        raise ParameterError("canister: cylinder_length is longer than the throat")
    rmax = max(MIX_RADII) * v["size_scale"]
    if 2 * (rmax + v["wire_radius"]) >= v["pitch"]:
        raise ParameterError(f"canister: a bead of radius {rmax:g} m could touch two turns of the coil (pitch "
                             f"{v['pitch']:g} m): one contact per bead and coil is assumed")
    if v["depth"] > 2 * R * (1 + 1e-9) and converging_top(geometry(v)) > v["height"]:
        raise ParameterError(f"canister: converging walls at {v['side_wall_angle']:g} deg from a depth of {v['depth']:g} m "
                             f"reach z = {converging_top(geometry(v)):.4g} m, above the canister's height")
    try:
        body_profile(geometry(v))
    except ValueError as e:
        raise ParameterError(f"canister: {e}") from None
    # the fill falls from its top to the throat's floor: refuse a time step at which that speed trips the
    # run-time guard (a bead moving more than MAX_STEP_FRACTION of its diameter a step) minutes later
    z_top = _fill_top(v, geometry(v), v["fill_mass"] / v["density"] / v["fill_packing"])
    dt = steps_dt(v)
    d_min = 2 * min(MIX_RADII) * v["size_scale"]
    speed = math.sqrt(2 * G * z_top)
    if speed * dt > MAX_STEP_FRACTION * d_min:
        raise ParameterError(f"canister: a bead falling from the fill's top (z = {z_top:.3g} m) reaches {speed:.3g} m/s, "
                             f"{speed * dt / d_min:.3g} of the smallest bead's diameter in a step of {dt:g} s (the "
                             f"run-time guard stops a run at {MAX_STEP_FRACTION:g}): lower contact_time or raise "
                             "steps_per_contact")


def _bead_radii(v: dict, rng) -> np.ndarray:
    """Radii (m) and species of the fill: Table 5.1's classes by number fraction (species k: radius
    ``MIX_RADII[k]``), ``fill_mass`` in all, in random order."""
    r = np.asarray(MIX_RADII) * v["size_scale"]
    frac = np.asarray(MIX_NUMBER_FRACTIONS)
    mean_mass = v["density"] * float(np.sum(frac * 4.0 / 3.0 * math.pi * r ** 3))
    n = max(1, int(round(v["fill_mass"] / mean_mass)))
    counts = counts_by_number_fraction(n, frac)
    perm = rng.permutation(int(np.sum(counts)))          # one order for both: species k is radius class k
    return np.repeat(r, counts)[perm], np.repeat(np.arange(len(r), dtype=np.int32), counts)[perm]


def _inside(g: dict):
    """inside(points (2,3), radius) of the fill region: the body above the throat's top, its walls and
    shoulders kept a radius away (the throat, with the coil and the insert, fills as the beads fall)."""
    R, LT, D = g["throat_radius"], g["throat_length"], g["depth"]
    z_foot = body_profile(g)[1, 1]
    over = 0.5 * (g["length"] - LT)
    ang = math.radians(g["shoulder_angle"])

    sec = 1.0 / math.cos(math.radians(g["side_wall_angle"]))

    def inside(pts, r):
        x, y, z = pts[0]
        if not (r <= y <= D - r and 2 * R + r <= z <= g["height"] - r):
            return False
        if abs(y - 0.5 * D) > float(free_half_depth(g, z)) - r * sec and float(free_half_depth(g, z)) < 0.5 * D:
            return False                                            # behind a converging wall
        reach = min(over, max(z - z_foot, 0.0) / math.tan(ang))     # the shoulders' x at height z
        margin = r / math.sin(ang) if z > z_foot else r
        return -reach + margin <= x <= LT + reach - margin
    return inside


def _fill_top(v: dict, g: dict, vol: float) -> float:
    """z (m) of the top of a loose fill of volume ``vol`` (m^3, the beads' over ``fill_packing``) laid
    above the throat; ParameterError when the canister cannot hold it."""
    prof = body_profile(g)
    zs = np.linspace(2 * g["throat_radius"], g["height"], 2001)
    width = np.interp(zs, [prof[0, 1], prof[1, 1], prof[2, 1], g["height"]],
                      [g["throat_length"], g["throat_length"], g["length"], g["length"]])
    depth = 2 * free_half_depth(g, zs)                           # less between converging walls
    if np.all(depth == g["depth"]):
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (width[1:] + width[:-1]) * np.diff(zs))]) * g["depth"]
    else:
        area = width * depth
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (area[1:] + area[:-1]) * np.diff(zs))])
    if cum[-1] < vol:
        raise ParameterError(f"canister: {v['fill_mass']:g} kg of beads at fill_packing {v['fill_packing']:g} do not "
                             f"fit above the throat ({cum[-1] * 1e6:.0f} cm^3 for {vol * 1e6:.0f} cm^3): lower the "
                             "mass or raise fill_packing")
    return float(np.interp(vol, cum, zs))


def _fill(v: dict, g: dict, radii, rng) -> np.ndarray:
    """Loose random fill, uniform along the canister above its throat, up to the height that holds the
    beads at ``fill_packing``."""
    over = 0.5 * (g["length"] - g["throat_length"])
    z_top = _fill_top(v, g, float(np.sum(4.0 / 3.0 * math.pi * radii ** 3)) / v["fill_packing"])
    rmax = float(max(radii))
    lo = (-over, 0.0, 2 * g["throat_radius"])
    hi = (g["throat_length"] + over, g["depth"], max(z_top, 2 * g["throat_radius"] + 4 * rmax))
    pos, _ = random_fill(lo, hi, radii, np.zeros(len(radii)), rng, inside=_inside(g), max_tries=2000)
    return pos


def coil_yield_force(v: dict, r_min: float) -> float:
    """N: the wall law's normal force on the smallest bead (radius r_min, m) at an overlap of
    ``coil_yield_overlap`` r_min, k_n = m (pi^2 + ln^2 e) / t_c^2."""
    m = v["density"] * 4.0 / 3.0 * math.pi * r_min ** 3
    return m * stiffness_factor(v["restitution"], v["contact_time"]) * v["coil_yield_overlap"] * r_min


def rotation(v: dict) -> Rotation:
    return Rotation(v["rpm"], on_time=v["dose_time"], off_time=v["rest_time"], start_time=v["settle_time"],
                    cycles=v["max_doses"])


def build(v: dict, rng) -> Model:
    check(v)
    g = geometry(v)
    R, LT, LO, D = g["throat_radius"], g["throat_length"], g["outlet_length"], g["depth"]
    if v["geometry"]:
        try:
            verts, faces = load_stl(v["geometry"])
        except MeshError as e:
            raise ParameterError(f"canister: geometry={v['geometry']}: {e}") from None
    else:
        verts, faces = body_mesh(g)
    radii, species = _bead_radii(v, rng)
    pos = _fill(v, g, radii, rng)
    parts = Particles(position=pos, radius=radii, half_shaft=0.0, density=v["density"], species=species,
                      tag=np.zeros(len(radii), np.int32))
    parts.tag = tags_by_height_layers(pos[:, 2], parts.mass, v["n_layers"])
    axis_origin = (0.0, 0.5 * D, R)
    ins = insert_mesh(g, v["screw"])       # static, like the canister: one mesh wall for both
    if ins is not None:
        faces = np.concatenate([faces, ins[1] + len(verts)])
        verts = np.concatenate([verts, ins[0]])
    meshes = [Mesh(verts, faces, name="canister" if ins is None else f"canister and screw {v['screw']}'s insert")]
    coil = Coil(origin=axis_origin, axis=(1.0, 0.0, 0.0), coil_radius=v["coil_radius"], pitch=v["pitch"],
                length=v["coil_length"], wire_radius=v["wire_radius"], handed=v["handed"], rotation=rotation(v),
                friction=v["coil_friction"], yield_force=coil_yield_force(v, float(radii.min())))
    rmax = float(radii.max())
    # past the weir and below the outlet's top: under the front shoulder, outside the canister
    sink = Sink((LT + LO + rmax, -1.0, -1.0), (LT + LO + 1.0, 1.0, 2 * R), name="past the weir")
    # the canister is closed below z = 0 but for the outlet: a bead lower than that has poured (one that
    # leaves the weir's lip with little speed falls down its outer face, short of the first box)
    over = 0.5 * (v["length"] - LT)
    below = Sink((-over - 1.0, -1.0, -1.0), (LT + LO + 1.0, D + 1.0, -rmax), name="below the canister")
    planes = [Plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), False, "side0"), Plane((0.0, D, 0.0), (0.0, -1.0, 0.0), False,
                                                                          "side1"),
              Plane((LT + LO, 0.5 * D, R), (-1.0, 0.0, 0.0), False, "exit gate", until=v["settle_time"], extent=R)]
    u, w_, ax = helix_frame_np(np.array([1.0, 0.0, 0.0]))
    pts = helix_points_np(axis_origin, u, w_, ax, v["coil_radius"], v["pitch"], v["coil_length"], 0.0, v["handed"],
                          max(200, int(40 * v["coil_length"] / v["pitch"])))
    container = {"segments": outline_segments(g, v["screw"]), "coil": pts.tolist()}
    return Model(particles=parts, contact=contact_law(v, len(MIX_RADII)), dt=steps_dt(v), planes=planes,
                 coils=[coil], meshes=meshes, sinks=[sink, below], container=container,
                 domain=((-over - 0.005, -0.002, -0.01), (LT + LO + 0.03, D + 0.002, v["height"] + 0.005)))


def cycle_time(v: dict) -> float:
    return v["dose_time"] + v["rest_time"]


def duration(v: dict) -> float:
    return v["settle_time"] + v["max_doses"] * cycle_time(v)


def schedule(v: dict) -> dict:
    """Series eight times per interval of Fig 5.14 would be too many: every sixteenth of a cycle (so
    that a sample falls at each dose's start and at half its turning time for the default times),
    frames at each dose's start and middle."""
    return dict(series_every=cycle_time(v) / 16.0, frames_every=cycle_time(v) / 2.0)


def _coil_window(v: dict, x):
    """Beads (mask) inside the last 3.36 pitches of the coil, within the throat's radius (Fig 5.10's dotted
    line: "the mass contained in 3.36 pitch, because the coil travels such a distance during each dose")."""
    R, D = v["throat_radius"], v["depth"]
    x_end = v["coil_length"]
    rad = np.hypot(x[:, 1] - 0.5 * D, x[:, 2] - R)
    return (x[:, 0] >= x_end - TURNS_PER_DOSE * v["pitch"]) & (x[:, 0] <= x_end) & (rad <= R)


def series(sim, v: dict) -> dict:
    s = sim.read()
    p = sim.model.particles
    alive = s["alive"]
    x = s["position"]
    m = p.mass
    out = dict(poured_mass=float(np.sum(m[~alive])), coil_angle=sim.coil_angle(0, sim.time),
               coil_window_mass=float(np.sum(m[alive & _coil_window(v, x)])))
    R, D, P = v["throat_radius"], v["depth"], v["pitch"]
    rad = np.hypot(x[:, 1] - 0.5 * D, x[:, 2] - R)
    inside = alive & (rad <= R)
    vol = 4.0 / 3.0 * math.pi * p.radius ** 3
    free = math.pi * R ** 2 * P - math.pi * v["wire_radius"] ** 2 * math.hypot(2 * math.pi * v["coil_radius"], P)
    for k in range(N_PITCH_BINS):
        sel = inside & (x[:, 0] >= k * P) & (x[:, 0] < (k + 1) * P)
        out[f"coil_density_pitch{k}"] = float(np.sum(vol[sel]) / free)
    return out


def _dose_windows(v: dict, n: int):
    return cycle_windows(n, v["dose_time"], v["rest_time"], t_start=v["settle_time"])


def _doses_so_far(v: dict, history: dict):
    """Dose masses (kg) of the complete cycles in the series."""
    t = np.asarray(history.get("time", []), float)
    if len(t) == 0:
        return np.zeros(0)
    done = int(np.floor((t[-1] - v["settle_time"]) / cycle_time(v) + 1e-9))
    if done <= 0:
        return np.zeros(0)
    poured = np.asarray(history["poured_mass"], float)
    edges = v["settle_time"] + cycle_time(v) * np.arange(done + 1)
    at = np.interp(edges, t, poured)
    return np.diff(at)


def done(sim, v: dict, history: dict) -> bool:
    """The run ends after a complete dose below ``stop_fraction`` of the largest one."""
    d = _doses_so_far(v, history)
    return bool(len(d) and v["stop_fraction"] > 0 and d.max() > 0 and d[-1] < v["stop_fraction"] * d.max())


def observables(sim, v: dict, history: dict) -> dict:
    p = sim.model.particles
    left = sim.removed_at.to_numpy()
    left = np.where(left >= 0, left, np.nan)
    n_done = int(np.floor((sim.time - v["settle_time"]) / cycle_time(v) + 1e-9))
    out = dict(blocking_angle_deg=blocking_angle_deg(2 * v["throat_radius"], v["weir_height"], v["outlet_length"]),
               n_doses=max(n_done, 0), n_beads=int(p.n), fill_mass_generated=float(p.mass.sum()))
    if n_done <= 0:
        return out
    starts, ends = _dose_windows(v, n_done)
    atol = 0.5 * sim.dt
    doses = dose_masses(left, p.mass, starts, ends, atol=atol)
    by_sp = dose_masses_by_species(left, p.mass, p.species, len(MIX_RADII), starts, ends, atol=atol)
    t = np.asarray(history["time"], float)
    window = np.interp(starts, t, np.asarray(history["coil_window_mass"], float))
    out.update(dose_mass=doses.tolist(), dose_mass_by_species=by_sp.tolist(),
               dose_npm=npm(doses, float(p.mass.sum())).tolist(), coil_window_mass_before_dose=window.tolist(),
               coil_fraction=[float(w / d) if d > 0 else None for w, d in zip(window, doses)],
               interval_mass=cycle_interval_masses(left, p.mass, starts, cycle_time(v), 8, reduce="sum",
                                                   atol=atol).tolist())
    if np.any(doses > 0):
        avg = average_dose(doses, v["dose_tolerance"])
        out.update(average_dose_mass=avg, normalized_dose=(doses / avg).tolist())
    if np.isfinite(left).sum() >= 2:
        # order of discharge (§5.5.4, "not a FIFO silo"): rank correlation of the removal time with the
        # bead's height as generated (+1: first in, first out) and with its distance from the front
        x0 = p.position
        out["discharge_rank_correlation_height"] = fifo_rank_correlation(x0[:, 2], left)["rho"]
        out["discharge_rank_correlation_front"] = fifo_rank_correlation(v["throat_length"] - x0[:, 0], left)["rho"]
    return out


SCENE = Scene(name="canister", summary="glass beads dosed out of the vending-machine canister by a rotating helical "
              "coil (ch. 5)", params=PARAMS, presets=PRESETS, build=build, duration=duration,
              observables=observables, series=series, schedule=schedule, done=done,
              thesis="§5.3-5.5, Tables 5.1-5.3")
