"""``cereal_box``: size segregation of spherical cereals in a vibrated box (thesis §2.3-2.5.1).

Set-up (Table 2.1, §2.4.1): plexiglass box 0.193 x 0.057 m, 0.27 m high (open at the top: the
lid is only put on to empty the box); Big cereals d = 11.8 mm, rho = 311 kg/m^3, and Mini cereals
d = 7.2 mm, rho = 345 kg/m^3, 50/50 by mass, 0.38 kg in all (710 Big + 2818 Mini). The box is
filled as four separately mixed layers: each layer holds a quarter of each species, placed at
random without overlap in its own horizontal slab (stacked from the floor) and dropped; the fill
layer is the particle ``tag`` (0 = bottom). After ``settle_time`` at rest the whole box (floor and
four walls) is shaken vertically at 12.5 Hz, Gamma = 2 (A = 3.18 mm).

Contact law: linear spring-dashpot per pair from (e, t_c) (thesis PLM02), k_t = 2/7 k_n.
Presets ``SS12`` ... ``SS27`` take e, mu_particle and mu_wall of Table 2.3 (``SS18`` = the default:
e 0.6, mu_p 0.15, mu_w 0.15, one of the three best sets of Table 2.4) and shake for 1200 s (20 min,
the last measurement; the italic entries of Table 2.3 were simulated to 820 s, see ``shake_time``).

Chosen values the thesis does not give (all parameters):
* ``contact_time`` = 5e-5 s. The thesis gives no cereal contact time (§2.6 lists "estimate cereal
  contact time" as a next step and warns, after LCB+94, against contact times long enough to bias
  convection). With t_c = 5e-5 s a Mini at the floor under the ~340 Pa weight of the 0.38 kg bed
  overlaps its neighbours by ~0.25 % of its diameter at rest and ~1 % at the 2 g peaks, i.e. the
  particles stay practically rigid, while dt = t_c / 20 = 2.5e-6 s keeps the run affordable.
* ``fill_packing`` = 0.2: solid fraction of each loose fill slab (random placement becomes slow
  above ~0.3); the fill is ~0.5 m tall and falls into the box within ``settle_time`` = 1 s.
* ``steps_per_contact`` = 20 (dt = t_c/20, twice the stability limit t_c/10).

Series (recorded over time): ``mini_fraction_layer0..3`` (mass fraction of Mini in each of the four
equal-mass layers, bottom to top, §2.5.1, ``analysis.segregation.layer_mass_fractions``),
``bed_height`` (m above the floor, mean top of the highest 5 %), ``kinetic_energy`` (J).
Observables: the final layer fractions (``mini_fraction``), the fractions at the start of shaking
(``initial_mini_fraction``), bed heights, the settling in percent of the bed height at the start of
shaking (Fig 2.6), and eq 2.6 (``relative_error``) against ``exp_mini_fractions`` when given.
"""
from __future__ import annotations

import numpy as np

from taichi_dem.analysis.segregation import bed_height, layer_mass_fractions, relative_error_eq26
from taichi_dem.engine.model import Model, Particles
from taichi_dem.engine.params import Param, ParameterError

from .base import Scene
from .builders import counts_by_mass_fraction, sphere_mass
from .containers import (CEREAL_BOX, box_params, contact_law, contact_params, fill_spheres_in_slabs,
                         floor_height, shake_window, time_params, vibrated_box, vibration_params)

N_LAYERS = 4

PARAMS = (
    *box_params(*CEREAL_BOX),
    Param("big_diameter", 0.0118, "m", "Big cereal diameter (Table 2.1)", float, 0.0, None, True),
    Param("big_density", 311.0, "kg/m^3", "Big cereal density (Table 2.1)", float, 0.0, None, True),
    Param("mini_diameter", 0.0072, "m", "Mini cereal diameter (Table 2.1)", float, 0.0, None, True),
    Param("mini_density", 345.0, "kg/m^3", "Mini cereal density (Table 2.1)", float, 0.0, None, True),
    Param("mini_mass_fraction", 0.5, "-", "Mini share of the total mass (Table 2.1)", float, 0.0, 1.0, True),
    Param("total_mass", 0.38, "kg", "mass of cereals in the box (§2.4.1)", float, 0.0, None, True),
    Param("fill_layers", 4, "-", "separately mixed layers the box is filled with (§2.4.1)", int, 1, 100),
    Param("fill_packing", 0.2, "-", "solid fraction of each loose random fill slab (chosen)", float, 0.01, 0.5),
    *contact_params(0.6, 5e-5, 0.15, 0.15,
                    why_tc=" (not in the thesis: chosen, see the module docstring)",
                    why_e=" (0.6 measured, §2.4.4)"),
    *vibration_params(12.5, 2.0),
    *time_params(1.0, 1200.0),
    Param("exp_mini_fractions", "", "-", "measured Mini mass fractions of the 4 layers, bottom to top, comma "
          "separated, for eq 2.6 (empty: not computed)", str),
)

# Table 2.3: (mu_particle, mu_wall, e)
TABLE_2_3 = {
    "SS12": (0.15, 0.01, 0.4), "SS14": (0.05, 0.01, 0.6), "SS15": (0.25, 0.01, 0.6), "SS16": (0.50, 0.01, 0.6),
    "SS17": (0.15, 0.15, 0.1), "SS18": (0.15, 0.15, 0.6), "SS19": (0.95, 0.01, 0.6), "SS20": (0.95, 0.01, 0.1),
    "SS21": (0.75, 0.01, 0.6), "SS22": (0.75, 0.01, 0.1), "SS24": (0.15, 0.15, 0.01), "SS25": (0.25, 0.01, 0.1),
    "SS26": (0.15, 0.01, 0.1), "SS27": (0.15, 0.01, 0.6),
}

PRESETS = {
    # ~190 particles in a 6 x 3 cm box, 0.3 s at rest then 0.2 s (2.5 cycles) of shaking; softer contacts
    "quick": dict(box_x=0.06, box_y=0.03, total_mass=0.02, fill_packing=0.25, contact_time=2e-4,
                  steps_per_contact=10, settle_time=0.3, shake_time=0.2),
    **{name: dict(friction=mp, wall_friction=mw, restitution=e) for name, (mp, mw, e) in TABLE_2_3.items()},
}


def _counts(v):
    m_big = float(sphere_mass(v["big_diameter"], v["big_density"]))
    m_mini = float(sphere_mass(v["mini_diameter"], v["mini_density"]))
    f = v["mini_mass_fraction"]
    n_big, n_mini = counts_by_mass_fraction(v["total_mass"], (1 - f, f), (m_big, m_mini))
    if f == 1.0:
        n_big = 0
    return n_big, n_mini


def _split(n, k):
    """n items into k near-equal groups."""
    return [n // k + (1 if i < n % k else 0) for i in range(k)]


def build(v: dict, rng) -> Model:
    n_big, n_mini = _counts(v)
    k = v["fill_layers"]
    if max(v["big_diameter"], v["mini_diameter"]) * 1.05 > min(v["box_x"], v["box_y"]):
        raise ParameterError("cereal_box: the box is narrower than a particle")
    radii, species = [], []
    for nb, nm in zip(_split(n_big, k), _split(n_mini, k)):
        sp = np.r_[np.zeros(nb, np.int32), np.ones(nm, np.int32)]
        radii.append(np.where(sp == 0, v["big_diameter"], v["mini_diameter"]) / 2)
        species.append(sp)
    pos, layer, top = fill_spheres_in_slabs(v["box_x"], v["box_y"], radii, v["fill_packing"], rng)
    species = np.concatenate(species)
    parts = Particles(position=pos, radius=np.concatenate(radii), half_shaft=0.0,
                      density=np.where(species == 0, v["big_density"], v["mini_density"]), species=species,
                      tag=layer)
    return vibrated_box(parts, contact_law(v, 2), v, max(top, v["box_z"]) + 0.01)


def _fractions(s, p):
    z = s["position"][:, 2]
    return layer_mass_fractions(z, p.mass, p.species, N_LAYERS, species_order=[0, 1])[:, 1]


def series(sim, v: dict) -> dict:
    s = sim.read()
    p = sim.model.particles
    e = sim.energies()
    out = {f"mini_fraction_layer{k}": float(x) for k, x in enumerate(_fractions(s, p))}
    out["bed_height"] = bed_height(s["position"][:, 2], p.radius, floor_z=floor_height(s))
    out["kinetic_energy"] = e["kinetic"] + e["rotational"]
    return out


def _exp_fractions(v):
    txt = v["exp_mini_fractions"].strip()
    if not txt:
        return None
    try:
        f = [float(x) for x in txt.split(",")]
    except ValueError:
        raise ParameterError(f"exp_mini_fractions={txt!r}: expected {N_LAYERS} comma-separated numbers") from None
    if len(f) != N_LAYERS or min(f) <= 0:
        raise ParameterError(f"exp_mini_fractions={txt!r}: expected {N_LAYERS} positive numbers, bottom to top")
    return np.array(f)


def observables(sim, v: dict, history: dict) -> dict:
    s = sim.read()
    p = sim.model.particles
    frac = _fractions(s, p)
    h = bed_height(s["position"][:, 2], p.radius, floor_z=floor_height(s))
    out = dict(n_big=int(np.sum(p.species == 0)), n_mini=int(np.sum(p.species == 1)),
               mini_fraction=frac.tolist(), bed_height=h,
               top_layer_mini_fraction=float(frac[-1]), bottom_layer_mini_fraction=float(frac[0]))
    idx = shake_window(history, v["settle_time"])
    if len(idx):
        k = int(idx[0])
        out["initial_mini_fraction"] = [float(history[f"mini_fraction_layer{j}"][k]) for j in range(N_LAYERS)]
        out["initial_bed_height"] = float(history["bed_height"][k])
        out["settling_percent"] = 100.0 * h / out["initial_bed_height"]
    exp = _exp_fractions(v)
    if exp is not None:
        out["relative_error"] = float(relative_error_eq26(frac, exp))
    return out


def _duration(v):
    _exp_fractions(v)
    return v["settle_time"] + v["shake_time"]


SCENE = Scene(name="cereal_box",
              summary="Big/Mini cereals 50/50 by mass in a vibrated 0.193 x 0.057 m box: Brazil-nut segregation",
              params=PARAMS, presets=PRESETS, build=build, duration=_duration, observables=observables,
              series=series, thesis="§2.3-2.5.1, Tables 2.1-2.4")
