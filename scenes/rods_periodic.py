"""``rods_periodic``: vertical ordering of rods in a box with lateral periodic boundaries (thesis §3.4-3.7,
Table 3.2).

Set-up: 256 spherocylinders D = 8.1 mm, total length L, rho = 2450 kg/m^3, start as a horizontal
lattice of 8 layers of 32 rods lying end to end along x with a gap of L/23 between tips (1 mm for
L = 23 mm); the cell is periodic along x with period 32 (L + gap) = 0.768 m x L / 23 mm: 0.768 m for
L = 23 mm and, as §3.4 says, "reduced proportionally to the reduction in particle length" (0.384 m for
L = 11.5 mm); 0.009 m thick between two flat walls (y). Floor and walls are shaken vertically at
12.5 Hz after ``settle_time``; presets ``Sim<k>_<Gamma>g`` cover every (L, Gamma) of Table 3.2 (e.g.
``Sim4_3g``: L = 23 mm at 3 g) and shake for 1400 s (Fig 3.7, 3.8).

The "very short inclined vibration" that perturbs the initial lattice (§3.5): the engine's Vibration
has one fixed direction for the whole run, so it cannot be inclined for a moment and vertical
afterwards. The perturbation is therefore an initial random (seeded by ``--seed``) velocity of each rod,
its components uniform up to ``perturb_speed`` = 0.05 m/s, and a spin whose components are uniform up
to ``perturb_speed / (L/2)`` (which components: ``perturb_planar``, below): the rods' kinetic energy
stays ~1-2 % of the rotation barrier U_R, so, like a short shake, it breaks the lattice's perfect
symmetry (different seeds = different initial states, the thesis' repetitions) without breaking the
lattice itself. A custom drive (rebuilding the simulation after a short inclined Vibration) would need
a second compile and the runner keeps one Simulation.
By default (``perturb_planar`` = 1) the perturbation lies in the box's plane x-z, as a shake inclined
along the box would: a lattice so perturbed feels no force across the box, ever, so the whole run stays
exactly planar, to the bit (a 2-D simulation in a 3-D code). ``perturb_planar=0`` perturbs all three
components of velocity and spin: rods then use the 0.9 mm clearance to tilt across the box (up to
asin(0.9 mm / (L - D)): 3.5 deg for L = 23 mm, 15 deg for L = 11.5 mm) and wedge between the front and
back walls, which slowed the long rods' ordering and stood the short rods up (README, sensitivity runs
with friction 0.25 and 0.75; not repeated with the glass values of today's default). The thesis
(§3.3-3.5) does not say which its runs were; the planar runs came closer to its trends.

Chosen values the thesis does not give (all parameters):
* ``restitution`` = 0.95 and ``friction`` = ``wall_friction`` = 0.95: Table 3.2 gives neither. The rods
  are glass (rho 2450 kg/m^3) and these are the values the thesis' own DEM gives its glass particles in
  §4.5.2 ("restitution coefficient is set to 0.95, friction is 0.95"). Over five and three seeds
  (README: t_c 1 ms, means over 600-1 400 s) the long rods at 3 g reach 67.5 +- 3.6 deg and the short
  ones (L 11.5 mm) stay at 51.6 +- 0.3 deg, "only slightly above the random angle of 45 deg" (§3.5).
  Until 2026-12-13 the default was e 0.9 (Fig 2.10's measured glass bead) with friction 0.75 (Table
  3.1's Sim. 3) everywhere: long rods 73-79 deg (seeds 0, 1), but the short ones at 59.2 +- 0.2 deg
  (seeds 0-2), above the random angle by more than the thesis shows. The floor's friction decides
  whether the long rods stand: with 0.25 at the floor they held 40-55 deg, with 0.25 everywhere they
  stalled near 32 deg (README, sensitivity runs).
* ``contact_time`` = 5e-5 s, as in ``rods_box``.
* ``gap_over_length`` = 1/23: the period 0.768 m = 32 x (23 + 1) mm of Sim. 4, scaled in proportion to L
  (§3.4). Until 2026-12-13 the gap was 1 mm for every L (period 32 (L + 1 mm), 4 % wider for L 11.5 mm);
  the proportional cell changed the short rods' angle at 3 g by 0-2 deg (README). ``layer_gap`` = 0.05 mm.
* ``vor_max_angle`` = 90 deg: the bound of the Vertical Ordering Ratio (the rods can stand upright in
  the periodic cell; ``analysis.rods.max_angle_in_layer`` gives tighter bounds for confined layers).
* ``energy_cycles`` = 5 vibration periods at the end of the run, sampled ``energy_samples_per_cycle``
  = 40 times each (series samples scheduled there, :func:`sample_times`, so that a run resumes like any
  other), for the peak of the mean fluctuant kinetic energy (eq 3.6).

Series: ``mean_angle``, ``bottom_layers_mean_angle`` (deg; the lowest 2/8 of the rods, Fig 3.6),
``bed_height`` (m), ``fluctuant_energy`` (eq 3.6, J). Observables: the same at the end, ``vor``,
``peak_fluctuant_energy`` (mean of the cycle maxima over the last ``energy_cycles``), the barriers
``U_R``, ``U_H``, ``U_V`` (eq 3.3-3.4), ``ek_over_ur``, ``ek_over_uv`` and ``regime`` (Fig 3.13).
"""
from __future__ import annotations

import math

import numpy as np

from taichi_dem.analysis.energy import classify_regime, peak_fluctuant_energy, potential_barriers
from taichi_dem.analysis.rods import vertical_ordering_ratio
from taichi_dem.engine.model import Model, Particles
from taichi_dem.engine.params import Param

from .base import Scene
from .builders import rod_lattice
from .containers import (check_rods_fit, contact_law, contact_params, shake_window, steps_dt, thin_box_walls,
                         time_params, vibration, vibration_params)
from .rods_box import series as _box_series

PARAMS = (
    Param("n_per_layer", 32, "-", "rods per lattice layer (end to end along x)", int, 1, 100000),
    Param("n_layers", 8, "-", "lattice layers", int, 1, 10000),
    Param("diameter", 0.0081, "m", "rod diameter D", float, 0.0, None, True),
    Param("length", 0.023, "m", "total rod length L (tip to tip)", float, 0.0, None, True),
    Param("gap_over_length", 1.0 / 23.0, "-", "gap between rod tips over the rod length L; period = "
          "n_per_layer L (1 + gap_over_length), 0.768 m for L 23 mm, in proportion to L (§3.4)",
          float, 0.0, 10.0),
    Param("layer_gap", 5e-5, "m", "gap between lattice layers at the start (chosen)", float, 0.0),
    Param("box_y", 0.009, "m", "inner thickness of the box", float, 0.0, None, True),
    Param("density", 2450.0, "kg/m^3", "rod density", float, 0.0, None, True),
    Param("perturb_speed", 0.05, "m/s", "largest initial random velocity component (seeded) that perturbs "
          "the lattice", float, 0.0, 10.0),
    Param("perturb_planar", 1, "-", "1: perturb in the x-z plane only, the whole run then stays exactly planar "
          "(no rod ever leaves y = box_y / 2 or tilts across the box); 0: perturb in 3-D", int, 0, 1),
    *contact_params(0.95, 5e-5, 0.95, 0.95, why_tc=" (not in the thesis: chosen, see rods_box)",
                    why_e=" (chosen: the thesis' DEM value for glass, §4.5.2)"),
    *vibration_params(12.5, 3.0),
    *time_params(0.05, 1400.0),
    Param("vor_max_angle", 90.0, "deg", "largest achievable angle, the VOR bound (chosen)", float, 0.0, 90.0, True),
    Param("energy_cycles", 5, "-", "vibration periods at the end sampled for the peak fluctuant energy", int, 1,
          100000),
    Param("energy_samples_per_cycle", 40, "-", "samples per period for the peak fluctuant energy", int, 4, 10000),
)

TABLE_3_2 = {  # simulation: (L in m, accelerations in g)
    "Sim4": (0.0230, (1, 1.2, 1.5, 2, 3, 4, 6)), "Sim5": (0.0175, (3,)), "Sim6": (0.0160, (1.5, 3, 4)),
    "Sim7": (0.0144, (3,)), "Sim8": (0.0129, (3,)), "Sim9": (0.0122, (3,)), "Sim10": (0.0119, (3,)),
    "Sim11": (0.0115, (2, 3, 4, 6)),
}

PRESETS = {
    # 4 layers of 8 rods (period 0.192 m), softer contacts, 0.25 s (3 cycles) at 3 g
    "quick": dict(n_per_layer=8, n_layers=4, contact_time=2e-4, steps_per_contact=10, shake_time=0.25,
                  energy_cycles=2, energy_samples_per_cycle=16),
    **{f"{sim}_{g:g}g": dict(length=L, peak_acceleration=float(g))
       for sim, (L, gs) in TABLE_3_2.items() for g in gs},
}


def tip_gap(v: dict) -> float:
    """Gap between the tips of neighbouring rods in the initial lattice (m)."""
    return v["gap_over_length"] * v["length"]


def period(v: dict) -> float:
    """Lateral period of the cell (m): n_per_layer (L + gap)."""
    return v["n_per_layer"] * (v["length"] + tip_gap(v))


def build(v: dict, rng) -> Model:
    check_rods_fit("rods_periodic", v)
    D, L = v["diameter"], v["length"]
    P = period(v)
    pos, q = rod_lattice(v["n_per_layer"], v["n_layers"], L, D, tip_gap(v), (0.0, 0.0, v["layer_gap"]),
                         "horizontal", layer_gap=v["layer_gap"], y=v["box_y"] / 2)
    n = len(pos)
    u = v["perturb_speed"]
    if v["perturb_planar"]:   # the draws of the runs made before the switch existed: same seed, same run
        vel = np.zeros((n, 3))
        vel[:, [0, 2]] = rng.uniform(-u, u, (n, 2))
        omega = np.zeros((n, 3))
        omega[:, 1] = rng.uniform(-1, 1, n) * u / (L / 2)
    else:
        vel = rng.uniform(-u, u, (n, 3))
        omega = rng.uniform(-1, 1, (n, 3)) * u / (L / 2)
    parts = Particles(position=pos, radius=np.full(n, D / 2), half_shaft=np.full(n, (L - D) / 2),
                      density=v["density"], species=0, orientation=q, velocity=vel, angular_velocity=omega)
    ly = v["box_y"]
    top = v["n_layers"] * (D + v["layer_gap"]) + 3 * L + 0.1
    return Model(particles=parts, contact=contact_law(v), dt=steps_dt(v), planes=thin_box_walls(ly),
                 vibration=vibration(v),
                 periodic=(P, None), periodic_origin=(0.0, 0.0), domain=((0, 0, -0.02), (P, ly, top)),
                 container={"box": [0, P, 0, ly, 0, top], "periodic_x": P})


def series(sim, v: dict) -> dict:
    return _box_series(sim, v)


def _barriers(v):
    return potential_barriers(v["diameter"], v["length"], v["density"])


def energy_window(v: dict, t_end: float):
    """(t0, T): the last ``energy_cycles`` periods T of a run ending at t_end (s), not before the shaking."""
    T = 1.0 / v["frequency"]
    return max(v["settle_time"], t_end - v["energy_cycles"] * T), T


def sample_times(v: dict, duration: float | None = None) -> list:
    """The series are also recorded ``energy_samples_per_cycle`` times a period over the last
    ``energy_cycles`` periods of the run (the peak of eq 3.6 is read from them); ``duration``: the run's
    end (s), default settle_time + shake_time."""
    t_end = v["settle_time"] + v["shake_time"] if duration is None else float(duration)
    t0, T = energy_window(v, t_end)
    step = T / v["energy_samples_per_cycle"]
    n = int(math.floor((t_end - t0) / step + 1e-9))
    return [t0 + k * step for k in range(n + 1)] + [t_end] if t_end > t0 else []


def _energy_observables(v: dict, history: dict, dt: float) -> dict:
    """The peak of eq 3.6 from the series samples scheduled by :func:`sample_times` for a run ending at
    the last sample (the regular samples between them left out: the peak depends on the sampling), the
    barriers of eq 3.3-3.4 and the regime of §3.7."""
    t = np.asarray(history.get("time", ()), float)
    if not len(t):
        return dict(peak_fluctuant_energy=float("nan"))
    want = np.unique(sample_times(v, float(t[-1])))
    k = np.clip(np.searchsorted(t, want), 1, max(len(t) - 1, 1))
    k = np.where(np.abs(t[k - 1] - want) < np.abs(t[k] - want), k - 1, k) if len(t) > 1 else np.zeros_like(k)
    sel = np.unique(k[np.abs(t[k] - want) <= 0.5 * dt])
    if len(sel) < 2:
        return dict(peak_fluctuant_energy=float("nan"))
    T = 1.0 / v["frequency"]
    peak = peak_fluctuant_energy(t[sel], np.asarray(history["fluctuant_energy"], float)[sel], period=T)
    b = _barriers(v)
    x, y = peak / float(b["U_R"]), peak / float(b["U_V"])
    return dict(peak_fluctuant_energy=peak, U_R=float(b["U_R"]), U_H=float(b["U_H"]), U_V=float(b["U_V"]),
                ek_over_ur=x, ek_over_uv=y, regime=str(classify_regime(x, y)))


def observables(sim, v: dict, history: dict) -> dict:
    out = series(sim, v)
    out["vor"] = vertical_ordering_ratio(out["bottom_layers_mean_angle"], v["vor_max_angle"])
    out["period"] = period(v)
    out.update(_energy_observables(v, history, sim.dt))
    idx = shake_window(history, v["settle_time"])
    if len(idx):
        k = int(idx[0])
        out["initial_mean_angle"] = float(history["mean_angle"][k])
        out["initial_bottom_layers_mean_angle"] = float(history["bottom_layers_mean_angle"][k])
    return out


SCENE = Scene(name="rods_periodic",
              summary="256 rods from a horizontal lattice in a laterally periodic vibrated cell: ordering vs L, Gamma",
              params=PARAMS, presets=PRESETS, build=build, duration=lambda v: v["settle_time"] + v["shake_time"],
              observables=observables, series=series, sample_times=sample_times, thesis="§3.4-3.7, Table 3.2")
