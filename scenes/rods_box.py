"""``rods_box``: vertical ordering of rods vibrated in a pseudo-2-D box (thesis §3.3, Table 3.1).

Set-up: box 0.186 m wide (x) and 0.009 m thick (y), 64 spherocylinders D = 8.1 mm, L = 23 mm (total
length, tip to tip), rho = 2450 kg/m^3; the whole box (floor and four walls) is shaken vertically at
12.5 Hz. Initial state (``initial``):
* ``horizontal``: the cubic-like lattice of Fig 3.3a, shafts along x, 8 rods end to end per layer
  (tip gaps of (0.186 - 8 L) / 8 = 0.25 mm), 8 layers;
* ``vertical``: shafts along z side by side, 22 per layer (gaps 0.36 mm), so 64 rods fill two layers
  and 20 of the 22 places of the third (Exp. 3, "does not allow to fill completely the third layer");
* ``random``: rods with random in-plane orientations placed without overlap in a loose region above
  the floor and poured (Sim. 1).
Presets (Table 3.1): ``Sim1`` random, 3 g, mu 0.25; ``Sim2`` horizontal, 3 g, mu 0.25; ``Sim3``
horizontal, 3 g, mu 0.75; ``Exp1`` horizontal 3 g, ``Exp2`` horizontal 2 g, ``Exp3`` vertical 2 g. All
shake for 1200 s (Fig 3.2-3.4).

Chosen values the thesis does not give (all parameters):
* ``restitution`` = 0.9: the rods are glass (rho 2450); 0.9 is the glass-bead value measured in
  §2.4.4 (Fig 2.10).
* ``contact_time`` = 5e-5 s: no value in ch. 3. A rod at the floor carries 8 rods' weight (0.2 N);
  with t_c = 5e-5 s the static overlap is ~0.25 % of D and ~1 % at the 3 g peaks (practically rigid),
  and dt = t_c / 20 = 2.5e-6 s.
* ``wall_friction`` = ``friction`` in each preset; the Exp presets, whose friction is "N/A", use 0.25
  (Sim. 2, which the thesis compares with Exp. 1; Sim. 3 with 0.75 agrees as well).
* ``settle_time`` = 0.05 s for the lattices (they are built 0.05 mm apart and just come to rest),
  1.0 s for the random pour (fall from up to ~0.3 m, then bouncing glass, e 0.9); ``lattice_gap`` =
  0.05 mm between layers.

Series: ``mean_angle`` (deg, all rods, ``analysis.rods.mean_angle_with_horizontal``),
``bottom_layers_mean_angle`` (deg, the lowest quarter of the rods: 2 of 8 layers), ``bed_height``
(m above the floor), ``fluctuant_energy`` (eq 3.6, J). Observables: the same at the end, the angles at
the start of shaking, and the centre-of-mass height gain in percent (§3.3: +4 % in Exp. 1).
"""
from __future__ import annotations

import math

import numpy as np

from taichi_dem.analysis.energy import mean_fluctuant_kinetic_energy
from taichi_dem.analysis.rods import bottom_layers_mean_angle, mean_angle_with_horizontal, rod_axis_from_quaternion
from taichi_dem.analysis.segregation import bed_height
from taichi_dem.engine.model import Model, Particles
from taichi_dem.engine.params import Param, ParameterError

from .base import Scene
from .builders import random_fill, rod_lattice
from .containers import (box_params, check_rods_fit, contact_law, contact_params, floor_height,
                         shake_window, time_params, vibrated_box, vibration_params)

PARAMS = (
    *box_params(0.186, 0.009, 0.3, "inner width of the box", "inner thickness of the box"),
    Param("n_rods", 64, "-", "number of rods", int, 1, 100000),
    Param("diameter", 0.0081, "m", "rod diameter D", float, 0.0, None, True),
    Param("length", 0.023, "m", "total rod length L (tip to tip)", float, 0.0, None, True),
    Param("density", 2450.0, "kg/m^3", "rod density", float, 0.0, None, True),
    Param("initial", "horizontal", "-", "initial state", str, choices=("horizontal", "vertical", "random")),
    Param("lattice_gap", 5e-5, "m", "gap between lattice layers at the start (chosen)", float, 0.0),
    Param("fill_fraction", 0.2, "-", "in-plane area fraction of the random pour region (chosen)", float, 0.01, 0.6),
    *contact_params(0.9, 5e-5, 0.25, 0.25, why_tc=" (not in the thesis: chosen, see the docstring)",
                    why_e=" (chosen: glass, Fig 2.10)"),
    *vibration_params(12.5, 3.0),
    *time_params(0.05, 1200.0),
)

TABLE_3_1 = {   # initial orientation, Gamma, friction
    "Sim1": ("random", 3.0, 0.25), "Sim2": ("horizontal", 3.0, 0.25), "Sim3": ("horizontal", 3.0, 0.75),
    "Exp1": ("horizontal", 3.0, 0.25), "Exp2": ("horizontal", 2.0, 0.25), "Exp3": ("vertical", 2.0, 0.25),
}

PRESETS = {
    # the full 64-rod lattice, softer contacts, 0.2 s (2.5 cycles) at 3 g
    "quick": dict(contact_time=2e-4, steps_per_contact=10, settle_time=0.05, shake_time=0.2),
    **{name: dict(initial=ini, peak_acceleration=g, friction=mu, wall_friction=mu,
                  settle_time=1.0 if ini == "random" else 0.05)
       for name, (ini, g, mu) in TABLE_3_1.items()},
}


def _lattice(v):
    D, L, W = v["diameter"], v["length"], v["box_x"]
    y = v["box_y"] / 2
    if v["initial"] == "horizontal":
        per = int(math.floor(W / L))
        if per < 1:
            raise ParameterError(f"rods_box: a rod of length {L:g} m does not fit box_x={W:g} m lying down")
        gap = W / per - L
        pos, q = rod_lattice(per, math.ceil(v["n_rods"] / per), L, D, gap, (0.0, 0.0, v["lattice_gap"]),
                             "horizontal", layer_gap=v["lattice_gap"], y=y)
    else:
        per = int(math.floor(W / (D * 1.001)))
        gap = W / per - D
        pos, q = rod_lattice(per, math.ceil(v["n_rods"] / per), L, D, gap, (0.0, 0.0, v["lattice_gap"]),
                             "vertical", layer_gap=v["lattice_gap"], y=y)
    return pos[: v["n_rods"]], q[: v["n_rods"]]


def _random(v, rng):
    D, L, W, T = v["diameter"], v["length"], v["box_x"], v["box_y"]
    n = v["n_rods"]
    area = D * (L - D) + math.pi * D ** 2 / 4
    h = n * area / (W * v["fill_fraction"])
    r = np.full(n, D / 2)
    hs = np.full(n, (L - D) / 2)
    for attempt in range(8):
        th = rng.uniform(0, math.pi, n)
        axes = np.stack([np.cos(th), np.zeros(n), np.sin(th)], axis=1)
        try:
            return random_fill((0, 0, 1e-4), (W, T, 1e-4 + h), r, hs, rng, axes=axes)
        except ParameterError:
            if attempt == 7:
                raise
            h *= 1.3


def build(v: dict, rng) -> Model:
    check_rods_fit("rods_box", v)
    D, L = v["diameter"], v["length"]
    pos, q = _random(v, rng) if v["initial"] == "random" else _lattice(v)
    n = len(pos)
    parts = Particles(position=pos, radius=np.full(n, D / 2), half_shaft=np.full(n, (L - D) / 2),
                      density=v["density"], species=0, orientation=q)
    return vibrated_box(parts, contact_law(v), v, max(float(pos[:, 2].max()) + L, v["box_z"]))


def rod_state(sim):
    """(heights above the floor, axes, state) of the rods."""
    s = sim.read()
    return s["position"][:, 2] - floor_height(s), rod_axis_from_quaternion(s["orientation"]), s


def series(sim, v: dict) -> dict:
    z, ax, s = rod_state(sim)
    p = sim.model.particles
    return dict(mean_angle=float(mean_angle_with_horizontal(ax)),
                bottom_layers_mean_angle=bottom_layers_mean_angle(z, ax),
                bed_height=bed_height(z, p.radius), centre_of_mass_height=float(np.mean(z)),
                fluctuant_energy=mean_fluctuant_kinetic_energy(s["velocity"], p.mass))


def observables(sim, v: dict, history: dict) -> dict:
    out = series(sim, v)
    idx = shake_window(history, v["settle_time"])
    if len(idx):
        k = int(idx[0])
        out["initial_mean_angle"] = float(history["mean_angle"][k])
        out["initial_bottom_layers_mean_angle"] = float(history["bottom_layers_mean_angle"][k])
        out["centre_of_mass_gain_percent"] = 100.0 * (out["centre_of_mass_height"]
                                                      / float(history["centre_of_mass_height"][k]) - 1.0)
    return out


SCENE = Scene(name="rods_box",
              summary="64 glass rods (D 8.1 mm, L 23 mm) in a vibrated pseudo-2-D box: vertical ordering",
              params=PARAMS, presets=PRESETS, build=build, duration=lambda v: v["settle_time"] + v["shake_time"],
              observables=observables, series=series, thesis="§3.3, Table 3.1")
