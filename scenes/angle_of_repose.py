"""``angle_of_repose``: the two-step angle of repose test of thesis §5.4 (Fig 5.7), glass-bead mix.

The bench: a cylindrical base of radius 15 mm (Ø 30 mm) surrounded by a cylindrical ring of
the same inner radius. The ring starts in its highest position and is filled with beads; it is
then lowered until its top edge is ``rim_height`` = 4.5 mm above the base, so that the column
above the rim partly collapses into a conical heap that stands on the base's own grains (the
4.5 mm under the rim), not on the base's surface. Beads that roll over the rim fall to the
table. The beads are the glass mixture of Table 5.1 (radii 2.25, 1.75, 1.25, 0.968, 0.75 mm,
number fractions 0.0161, 0.0521, 0.1053, 0.1737, 0.6528), one species per size class; the
thesis measured 28.8 +- 1.5 deg for it.

How the engine plays it (z = 0 is the base's top, the ring's axis is the z axis):

1. *Ring high* (``settle_time``): a vertical :class:`Cylinder` wall of radius ``base_radius``
   on the floor plane z = 0; the beads are generated at random, non-overlapping, loose (solid
   fraction ``fill_fraction``) inside it, in the shape of the settled fill stretched upwards,
   and settle into a column of ``fill_height`` topped by a first heap (``first_heap_deg``, of
   which little survives the settling of frictional spheres).
2. *Ring lowered* (``collapse_time``): a Cylinder wall is infinite in z and cannot move, so the
   ring is removed by ending the confinement: a second :class:`Model` without the cylinder is
   built from the state of the first (positions, orientations, velocities; the tangential
   springs start again from zero) and a second :class:`Simulation` continues the run on the
   same clock (``time_origin``) and the same run file. What the lowered ring still holds --
   the beads that lie wholly below its rim (top z + r <= ``rim_height``) -- stays in place:
   those beads (``tag`` 1) are made ``base_layer_mass_factor`` times denser, which leaves
   their contacts' durations and restitutions unchanged (k and c scale with the effective
   mass, that of the lighter bead against a heap bead) while the heap's forces no longer move
   them; their own weight would still spread a layer that no wall holds, so every
   ``check_every`` seconds they are also put back where they were, at rest (host-side, on the
   state's fields: :func:`pin`). A rough base of the heap's own grains, as the thesis intends.
   The ring itself is removed at once (a dam break), a faster collapse than lowering it by
   hand, which likely leaves a flatter heap (not measured). The floor z = 0 is
   infinite in the engine (there is no finite disc wall), so beads that leave the heap would
   pile up around it; instead, every ``check_every`` seconds, host-side, the beads outside the
   ring (distance to the axis > ``base_radius``) whose centre has dropped below the rim are
   marked not alive (``state.alive``, then ``rebuild``): on the bench they have fallen past
   the rim edge to the table. Their last positions stay in the run file with ``alive`` false.

Observables (final, ``drive``), angles in degrees:

* ``angle_from_image_deg``: from rendered side views of the alive beads
  (:func:`taichi_dem.render.render_frame`, 1280 x 720): ``n_views`` photographs around the heap
  (turned about its axis by 180 deg / n_views), each analysed like a bench photograph --
  top surface by :func:`analysis.profile.analyze_profile`, both flanks fitted by
  :func:`analysis.heap.flank_angles` between 20 and 80 % of the heap height above the rim (the
  ring's top edge, the foot; :func:`analysis.heap.heap_angle_from_image` makes the same two calls
  but ends a flank at the first jump of 6 pixel columns, which on a rendered heap of real beads is
  the first bead-sized step); the mean of all flanks. ``angle_from_side_image_deg``: the first view.
* ``angle_from_positions_deg``: :func:`analysis.heap.heap_angle_from_positions`, the tops of the
  surface beads against their distance to the axis, fitted between 0.2 and 0.8 ``base_radius``.
* ``angle_from_positions_silhouette_deg``: the same flank fit on the side views' top edges computed
  from the positions alone (:func:`silhouette_from_positions`), i.e. the quantity the images
  measure; ``silhouette_difference_deg`` = image - this, the error of rendering + image analysis.
* ``conical_angle_deg``: atan(apex height above the rim / base radius) from the first view, the
  thesis' "conical geometry" estimate; ``thesis_angle_deg`` = 28.8.
* counts (``n_beads``, ``n_base_layer``, ``n_heap``, ``n_removed``), ``heap_height`` above the rim,
  ``settled_column_height`` at the end of step 1, kinetic energies at the end.

The two position-based angles differ by a few degrees on a small heap: the silhouette is the
upper envelope of the surface seen over a strip of depth (an extreme value, higher where the
strip holds more beads, i.e. towards the foot), the surface-bead fit its mean, over a radial
rather than a height band.

Run-file notes: ``/particles/mass`` holds the step-1 masses (the base layer's are
``base_layer_mass_factor`` times larger in step 2); the container outline is the ring in its
final position. The ``sim_time`` and ``steps`` that ``run_scene`` reports are those of both
steps together (copied onto the step-1 Simulation, the one the runner holds).
"""
from __future__ import annotations

import math

import numpy as np

from taichi_dem.engine.model import Cylinder, Model, Particles, Plane
from taichi_dem.engine.params import Param, ParameterError

from .base import Scene
from .builders import counts_by_number_fraction, random_fill
from .containers import contact_law

# Table 5.1: composition of the glass mixture
MIX_RADII = (0.00225, 0.00175, 0.00125, 0.000968, 0.00075)          # m
MIX_NUMBER_FRACTIONS = (0.0161, 0.0521, 0.1053, 0.1737, 0.6528)
THESIS_ANGLE_DEG = 28.8   # +- 1.5 deg over six repetitions (§5.4)

PARAMS = (
    Param("base_radius", 0.015, "m", "radius of the base and inner radius of the ring", float, 0.0, None, True),
    Param("rim_height", 0.0045, "m", "height of the lowered ring's top edge above the base", float, 0.0, None, True),
    Param("fill_height", 0.008, "m", "level of the column the raised ring is filled to, above the base", float, 0.0,
          None, True),
    Param("first_heap_deg", 35.0, "deg", "angle of the first heap poured on top of the filled ring", float, 0.0, 60.0),
    Param("fill_fraction", 0.3, "-", "solid fraction of the loose random fill the beads start in (the fill region "
          "is the settled shape at solid fraction 0.6 stretched vertically by 0.6 / fill_fraction)", float, 0.05,
          0.45),
    Param("mix", "table5.1", "-", "bead sizes: all five classes of Table 5.1, or only its two smallest (P4, P5, "
          "number fractions renormalised)", str, choices=("table5.1", "small")),
    Param("size_scale", 1.0, "-", "factor on all the radii of Table 5.1", float, 0.1, 10.0),
    Param("density", 2500.0, "kg/m^3", "glass density", float, 0.0, None, True),
    Param("restitution", 0.9, "-", "coefficient of restitution e of glass beads (Fig 2.10), beads and walls",
          float, 0.0, 1.0, True),
    Param("contact_time", 2e-4, "s", "contact duration t_c", float, 0.0, None, True),
    Param("friction", 0.5, "-", "bead-bead Coulomb coefficient", float, 0.0, 10.0),
    Param("wall_friction", 0.5, "-", "bead-base and bead-ring Coulomb coefficient", float, 0.0, 10.0),
    Param("rolling_friction", 0.0, "-", "rolling resistance mu_r of bead-bead and bead-wall contacts (the constant "
          "directional torque mu_r k_n xi_n r_eff of Ai et al. 2011, model A; LIGGGHTS rolling_friction cdt); 0: none, "
          "as in the thesis' DEM (docs/physics.md)", float, 0.0, 1.0),
    Param("kt_over_kn", 2.0 / 7.0, "-", "tangential over normal stiffness", float, 0.0, 10.0, True),
    Param("dt", 2e-5, "s", "time step (<= t_c / 10)", float, 0.0, None, True),
    Param("settle_time", 0.25, "s", "step 1: settling in the raised ring", float, 0.0, None, True),
    Param("collapse_time", 0.4, "s", "step 2: after the ring is lowered (default duration = both)", float, 0.0,
          None, True),
    Param("check_every", 0.001, "s", "interval of the host-side updates: base layer held in place, removal of "
          "beads fallen past the rim", float, 0.0, None, True),
    Param("n_views", 6, "-", "side views around the heap for the image angle", int, 1, 90),
    Param("base_layer_mass_factor", 1e6, "-", "density factor of the beads held under the lowered rim", float,
          1.0, 1e12),
)

PRESETS = {
    # a few hundred beads on a Ø 18 mm base, a 3 mm rim: runs in well under 20 s on one CPU thread
    "quick": dict(base_radius=0.009, rim_height=0.0008, fill_height=0.0008, mix="small", size_scale=0.5,
                  contact_time=1e-3, dt=1e-4, settle_time=0.1, collapse_time=0.3),
    # the bench of §5.4: Ø 30 mm base, rim 4.5 mm above it, about 2000 beads of Table 5.1
    "thesis": {},
    # the same with rolling resistance mu_r 0.3 (docs/validation.md: over 4 seeds the conical angle
    # atan(height / radius) goes from 23.6 +- 1.4 deg without it to 28.2 +- 2.2, the thesis' 28.8 +- 1.5)
    "thesis_rolling": dict(rolling_friction=0.3),
}


def _fill_volume(v):
    """Bulk volume (m^3) of the settled fill: the column up to fill_height plus the first heap on it."""
    R = v["base_radius"]
    return math.pi * R ** 2 * (v["fill_height"] + R * math.tan(math.radians(v["first_heap_deg"])) / 3.0)


def _counts(v):
    """Radii (m) of the size classes, beads per class (solid fraction 0.6 of the fill), mean bead volume."""
    r = np.asarray(MIX_RADII) * v["size_scale"]
    frac = np.asarray(MIX_NUMBER_FRACTIONS)
    if v["mix"] == "small":
        frac = np.where(np.arange(len(r)) >= 3, frac, 0.0)
        frac = frac / frac.sum()
    mean_vol = float(np.sum(frac * 4.0 / 3.0 * math.pi * r ** 3))
    n = int(round(0.6 * _fill_volume(v) / mean_vol))
    counts = counts_by_number_fraction(max(n, 10), frac)
    return r[np.asarray(counts) > 0].max(), r, counts, mean_vol


def _law(v):
    return contact_law(v, len(MIX_RADII))


def _container(v):
    """Outline for the renderer: the ring in its final (lowered) position, from the base up to the rim."""
    return {"cylinder": {"centre": [0.0, 0.0], "radius": v["base_radius"], "zmin": 0.0, "zmax": v["rim_height"]}}


def _domain(v, top):
    R = v["base_radius"]
    pad = 2 * R
    return ((-R - pad, -R - pad, -0.005), (R + pad, R + pad, top))


def _fill_positions(v, r, rng):
    """Loose start: random non-overlapping bead centres (:func:`scenes.builders.random_fill`) inside
    the ring, under the settled fill's surface (column plus first heap) stretched vertically by
    0.6 / fill_fraction."""
    R = v["base_radius"]
    n = len(r)
    stretch = 0.6 / v["fill_fraction"]
    slope = math.tan(math.radians(v["first_heap_deg"]))
    h_col, h_top = stretch * v["fill_height"], stretch * (v["fill_height"] + R * slope)

    def inside(points, rad):
        rho = np.hypot(points[:, 0], points[:, 1])
        return bool(np.all((rho <= R - rad) & (points[:, 2] + rad <= h_col + stretch * (R - rho) * slope)))

    pos, _ = random_fill((-R, -R, 0.0), (R, R, h_top), r, np.zeros(n), rng, axes=np.tile([0.0, 0.0, 1.0], (n, 1)),
                         inside=inside, max_tries=5000)
    return pos


def build(v: dict, rng) -> Model:
    """Step 1: the raised ring (a Cylinder wall on the floor z = 0) with a loose fill (:func:`_fill_positions`)."""
    R = v["base_radius"]
    r_max, radii, counts, mean_vol = _counts(v)
    if 2 * r_max >= R:
        raise ParameterError(f"angle_of_repose: base_radius={R:g} m is smaller than the largest bead diameter")
    if v["rim_height"] <= r_max:
        raise ParameterError(f"angle_of_repose: rim_height={v['rim_height']:g} m must exceed the largest bead "
                             f"radius {r_max:g} m (beads fallen off the rim are told apart by their height)")
    if v["fill_height"] < v["rim_height"]:
        raise ParameterError(f"angle_of_repose: fill_height={v['fill_height']:g} m is below "
                             f"rim_height={v['rim_height']:g} m (the ring is filled at least to its final rim)")
    species = np.repeat(np.arange(len(radii)), counts).astype(np.int32)
    # radii on a 2^-17 m (7.6 um) grid and a power-of-two Verlet skin: the neighbour criterion's sum
    # r_i + r_j + skin is then exact in f32 whatever order the compiler adds it in (under Taichi's
    # fast math an inexact sum can differ in the last bit between (i, j) and (j, i), and the engine
    # stops with "one-sided neighbour entries" on a polydisperse fill)
    q = 2.0 ** -17
    r = np.maximum(np.round(radii[species] / q), 1.0) * q
    skin = 2.0 ** round(math.log2(0.2 * 2.0 * float(np.mean(r))))
    pos = _fill_positions(v, r, rng)
    parts = Particles(position=pos, radius=r, half_shaft=0.0, density=v["density"], species=species)
    return Model(particles=parts, contact=_law(v), dt=v["dt"], planes=[Plane((0, 0, 0), (0, 0, 1), False, "base")],
                 cylinder=Cylinder((0.0, 0.0), R, False, "ring"), domain=_domain(v, float(pos[:, 2].max()) + 0.01),
                 container=_container(v), skin=skin)


def lowered_ring_model(v: dict, model1: Model, state: dict) -> tuple[Model, np.ndarray]:
    """Step 2: the same beads without the ring; the beads wholly under the rim are the (heavy) base
    layer. Returns (model, base-layer mask)."""
    p1 = model1.particles
    x = state["position"]
    base = (x[:, 2] + p1.radius <= v["rim_height"]) & state["alive"]
    density = np.where(base, p1.density * v["base_layer_mass_factor"], p1.density)
    vel = np.where(base[:, None], 0.0, state["velocity"])
    omega = np.where(base[:, None], 0.0, state["angular_velocity"])
    top = float(x[:, 2].max()) + 0.01
    parts = Particles(position=x, radius=p1.radius, half_shaft=0.0, density=density, species=p1.species,
                      tag=base.astype(np.int32), orientation=state["orientation"], velocity=vel,
                      angular_velocity=omega)
    m2 = Model(particles=parts, contact=model1.contact, dt=model1.dt, planes=list(model1.planes),
               domain=_domain(v, top), container=model1.container, skin=model1.skin)
    return m2, base


def fallen(v: dict, state: dict) -> np.ndarray:
    """Alive beads outside the ring whose centre is below the rim: they have fallen past its edge."""
    x = state["position"]
    rho = np.hypot(x[:, 0], x[:, 1])
    return state["alive"] & (rho > v["base_radius"]) & (x[:, 2] < v["rim_height"])


def image_angle(image, meta, rim_height: float) -> dict:
    """Heap angle (deg) from one rendered side view: the top surface z(x) of the material
    (:func:`analysis.profile.analyze_profile`), both flanks fitted between 20 and 80 % of the heap
    height above the rim (:func:`analysis.heap.flank_angles` with the rim as the foot: the ring's top
    edge, visible on the bench photographs). Also ``conical_deg`` = atan(apex height above the rim /
    base radius), the thesis' "conical geometry" estimate, needs the base radius: left to the caller."""
    from taichi_dem.analysis.heap import flank_angles
    from taichi_dem.analysis.profile import analyze_profile

    prof = analyze_profile(image, meta)
    res = flank_angles(prof["x"], prof["z"], base_z=rim_height, jump=np.inf)
    res["x"], res["z"] = prof["x"], prof["z"]
    return res


def _radial_band_angle(x, z, lo_m: float, hi_m: float) -> float:
    """Mean flank angle (deg) of a profile z(x) fitted by lines over lo_m <= |x| <= hi_m on each side of
    the axis x = 0 (the band the position fit uses)."""
    out = []
    for sgn in (-1.0, 1.0):
        sel = np.isfinite(z) & (sgn * x >= lo_m) & (sgn * x <= hi_m)
        if sel.sum() >= 3:
            out.append(math.degrees(math.atan(abs(np.polyfit(x[sel], z[sel], 1)[0]))))
    return float(np.mean(out)) if out else float("nan")


def silhouette_from_positions(pos: np.ndarray, rad: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Top edge of the side view (along y) of spheres, from their positions alone: over each abscissa
    x (m), max_i z_i + sqrt(r_i^2 - (x - x_i)^2); NaN where no sphere is."""
    out = np.full(len(x), -np.inf)
    for k in range(0, len(pos), 2048):
        p, r = pos[k:k + 2048], rad[k:k + 2048]
        h2 = r[None, :] ** 2 - (x[:, None] - p[None, :, 0]) ** 2
        out = np.maximum(out, np.where(h2 >= 0, p[None, :, 2] + np.sqrt(np.clip(h2, 0, None)), -np.inf).max(axis=1))
    return np.where(np.isfinite(out), out, np.nan)


def _rotate_z(a: np.ndarray, phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return a @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T


def measure(v: dict, state: dict, radius: np.ndarray, width: int = 1280, height: int = 720,
            n_views: int | None = None) -> dict:
    """Heap angle (deg) from the positions of the alive beads and, independently, from rendered side
    views of them: ``n_views`` photographs around the heap (the side view of the heap turned about its
    axis by k * 180 deg / n_views), each giving two flanks; ``angle_from_image_deg`` is the mean of all
    the flanks, ``angle_from_side_image_deg`` that of the first (unturned) side view alone."""
    from taichi_dem.analysis.heap import flank_angles, heap_angle_from_positions
    from taichi_dem.render.renderer import render_frame

    n_views = int(v["n_views"] if n_views is None else n_views)
    alive = state["alive"]
    pos = state["position"][alive]
    rad = radius[alive]
    R, rim = v["base_radius"], v["rim_height"]
    from_pos = heap_angle_from_positions(pos, rad, center=(0.0, 0.0), base_radius=R)
    flanks, radial, first, images, sil = [], [], None, [], []
    xs = np.arange(-1.2 * R, 1.2 * R, 0.02 * float(np.min(rad)))
    half = np.max(np.abs(pos[:, :2])) + np.max(rad)
    bounds = [-1.05 * half, 1.05 * half, -1.05 * half, 1.05 * half, -0.05 * half, float(np.max(pos[:, 2] + rad))
              + 0.05 * half]
    for k in range(n_views):
        p = _rotate_z(pos, math.pi * k / n_views)
        # spheres: the orientation does not change the image
        image, meta = render_frame(p, None, rad, None, None, view="side", width=width, height=height,
                                   bounds=bounds)
        r = image_angle(image, meta, rim)
        flanks += [r["left_deg"], r["right_deg"]]
        fs = flank_angles(xs, silhouette_from_positions(p, rad, xs), base_z=rim, jump=np.inf)
        sil += [fs["left_deg"], fs["right_deg"]]
        radial.append(_radial_band_angle(r["x"], r["z"], 0.2 * R, 0.8 * R))
        if first is None:
            first = r
        images.append((image, meta))
    img_deg = float(np.mean(flanks))
    top = float(np.max(pos[:, 2] + rad))
    return dict(angle_from_positions_deg=from_pos["angle_deg"], angle_from_image_deg=img_deg,
                angle_difference_deg=img_deg - from_pos["angle_deg"],
                angle_from_positions_silhouette_deg=float(np.mean(sil)),
                silhouette_difference_deg=img_deg - float(np.mean(sil)),
                angle_from_side_image_deg=first["angle_deg"],
                side_left_deg=first["left_deg"], side_right_deg=first["right_deg"],
                image_flank_spread_deg=float(np.std(flanks)),
                angle_from_image_radial_band_deg=float(np.nanmean(radial)),
                conical_angle_deg=math.degrees(math.atan((first["apex_z"] - rim) / R)),
                n_views=n_views, n_surface_fit=from_pos["n_fit"], heap_height=top - rim, heap_top=top,
                images=images)


def pin(sim, rows: np.ndarray, position: np.ndarray) -> None:
    """Host-side: put particles ``rows`` back at ``position`` (M, 3) m, at rest (both the estimated
    and the leapfrog velocities, spin and angular momentum zero) in the buffer the next step reads."""
    st = sim.state
    b = st.buffer
    dt = st._np()
    for field, value in ((st.pos, position), (st.vel, 0.0), (st.omega, 0.0)):
        a = field.to_numpy()
        a[b, rows] = value
        field.from_numpy(a.astype(dt))
    for field in (st.vhalf, st.angmom):
        a = field.to_numpy()
        a[rows] = 0.0
        field.from_numpy(a.astype(dt))


def drive(ctx) -> dict:
    """Step 1 in the raised ring, then step 2 without it, removing fallen beads every check_every."""
    from taichi_dem.engine.simulation import Simulation

    v = ctx.values
    sim1 = ctx.sim
    ctx.advance_to(v["settle_time"])
    s1 = sim1.read()
    p1 = sim1.model.particles
    column = float(np.percentile(s1["position"][:, 2] + p1.radius, 99))
    model2, base = lowered_ring_model(v, sim1.model, s1)
    sim2 = Simulation(model2)
    sim2.time_origin = sim2.time = sim1.time
    ctx.sim = sim2
    rows = np.flatnonzero(base)
    x_base = s1["position"][rows]
    t_end = v["settle_time"] + v["collapse_time"]
    removed = 0
    while sim2.time < t_end - 0.5 * sim2.dt:
        ctx.advance_to(min(t_end, sim2.time + v["check_every"]))
        pin(sim2, rows, x_base)
        s = sim2.read()
        gone = fallen(v, s)
        if gone.any():
            alive = s["alive"] & ~gone
            sim2.state.alive.from_numpy(alive.astype(np.int32))
            sim2.rebuild()
            removed += int(gone.sum())
    s = sim2.read()
    e = sim2.energies()
    free = s["alive"] & ~base
    ke_free = 0.5 * float(np.sum(p1.mass[free] * np.sum(s["velocity"][free] ** 2, axis=1)))
    out = measure(v, s, p1.radius)
    out.pop("images")
    out.update(thesis_angle_deg=THESIS_ANGLE_DEG, n_beads=int(p1.n), n_base_layer=int(base.sum()),
               n_heap=int(free.sum()), n_removed=removed, settled_column_height=column,
               kinetic_energy_heap=ke_free, kinetic_energy=e["kinetic"] + e["rotational"])
    return out


def duration(v):
    return v["settle_time"] + v["collapse_time"]


SCENE = Scene(name="angle_of_repose",
              summary="two-step angle of repose test (§5.4): ring filled with the Table 5.1 glass beads, lowered "
                      "to 4.5 mm above a Ø 30 mm base",
              params=PARAMS, presets=PRESETS, build=build, duration=duration, drive=drive, thesis="§5.4")
