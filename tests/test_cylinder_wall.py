"""Cylinder walls (walls/cylinder.py): contacts with the inside of a vertical cylinder, at rest and
carried by the container's vibration (position and velocity), against closed forms.

* a sphere pressed by a sideways gravity against a cylinder shaken sideways (Gamma 0.5 < 1, so it
  never leaves the wall), starting at the wall's velocity, rides with it: its centre stays at the wall's offset plus the static
  overlap m g / k_n (1.0e-6 m at t_c = 1 ms), far below the amplitude (0.31 mm);
* a sphere thrown radially (in an oblique direction of the x-y plane) at the wall rebounds with e in
  t_c: the contact is one-dimensional along the radius;
* a rod across the cylinder (axis along y, half shaft h) moving along +x strikes with both ends at
  once, at angle phi to the x axis (sin phi = h / (R - r)): the y forces and torques cancel, and
  along x m x'' = -2 cos^2 phi (k x + c x'), the law scaled by alpha = 2 cos^2 phi
  (:func:`closed_forms.scaled_impact`). mu = 0: no tangential force."""
import math

import numpy as np
import pytest

from taichi_dem.engine.model import ContactLaw, Cylinder, Model, Particles, Vibration, quat_axis_np
from taichi_dem.engine.simulation import Simulation

from closed_forms import scaled_impact
from contact_probe import track

R = 0.02         # cylinder radius (m)
DOMAIN = ((-0.03, -0.03, -0.03), (0.03, 0.03, 0.03))


def cylinder_model(parts, e, tc, n, moves=False, **kw):
    law = ContactLaw.uniform(1, e, tc, 0.0)
    return Model(particles=parts, contact=law, dt=tc / n, cylinder=Cylinder((0.0, 0.0), R, moves),
                 domain=DOMAIN, **kw)


def test_sphere_pressed_on_a_sideways_shaken_cylinder_rides_with_it(ti_f64):
    r, tc, g = 0.002, 1e-3, 9.81
    vib = Vibration(frequency=20.0, peak_acceleration=0.5, direction=(1.0, 0.0, 0.0))
    # it starts at the wall's velocity A omega (the offset is a sine): no impact at the start
    p = Particles(position=[[-(R - r), 0.0, 0.0]], radius=[r], half_shaft=0.0, density=2500.0, species=0,
                  velocity=[[vib.amplitude * 2 * math.pi * vib.frequency, 0.0, 0.0]])
    sim = Simulation(cylinder_model(p, 0.6, tc, 50, moves=True, vibration=vib, gravity=(-g, 0.0, 0.0)))
    kf = (math.pi ** 2 + math.log(0.6) ** 2) / tc ** 2    # k_n / m
    static = g / kf                                      # 1.0e-6 m
    err = []
    for _ in range(100):                                 # two periods
        sim.step(50)
        s = sim.read()
        wall_x = -R + s["container_offset"][0]           # the wall's point on the -x side
        err.append(s["position"][0, 0] - (wall_x + r - static))
        assert abs(s["position"][0, 1]) < 1e-15 and abs(s["position"][0, 2]) < 1e-15
    # dynamic overlap m (g + a) / k: the offset's acceleration adds at most Gamma = 0.5 of the static
    assert vib.amplitude == pytest.approx(3.1e-4, rel=0.01)
    assert np.max(np.abs(err)) < 0.6 * static


def test_sphere_rebounds_off_the_inside_with_the_closed_form(ti_f64):
    r, tc, e, v = 0.002, 1e-4, 0.6, 1.0
    d = np.array([math.cos(0.7), math.sin(0.7), 0.0])     # an oblique radial direction
    x0 = (R - r - 2e-5) * d
    p = Particles(position=[x0], radius=[r], half_shaft=0.0, density=2500.0, species=0, velocity=[v * d])
    sim = Simulation(cylinder_model(p, e, tc, 100, gravity=(0.0, 0.0, 0.0)))
    res = track(sim, lambda s: [R - r - np.hypot(*s["position"][0, :2])],
                lambda s: [-(s["velocity_half"][0] @ d)], steps=int(1.5 * 100) + 20)
    assert res["touches"][0] == 1
    assert res["restitution"][0] == pytest.approx(e, rel=1e-3)
    assert res["duration"][0] == pytest.approx(tc, rel=1e-3)


def test_rod_strikes_the_inside_with_both_ends_at_once(ti_f64):
    r, h, tc, e, v = 0.002, 0.008, 1e-4, 0.6, 1.0
    x_touch = math.sqrt((R - r) ** 2 - h ** 2)
    cos_phi = x_touch / (R - r)
    p = Particles(position=[[x_touch - 2e-5, 0.0, 0.0]], radius=[r], half_shaft=[h], density=1000.0, species=0,
                  orientation=[[math.sqrt(0.5), -math.sqrt(0.5), 0.0, 0.0]], velocity=[[v, 0.0, 0.0]])
    assert np.allclose(quat_axis_np(p.orientation)[0], [0.0, 1.0, 0.0])
    sim = Simulation(cylinder_model(p, e, tc, 100, gravity=(0.0, 0.0, 0.0)))
    res = track(sim, lambda s: [R - r - math.hypot(s["position"][0, 0], h)],
                lambda s: [-s["velocity_half"][0, 0]], steps=150)
    s = sim.read()
    e_want, tc_want = scaled_impact(e, tc, 2 * cos_phi ** 2)
    assert e_want < e - 0.05                              # cos phi = 0.896: alpha = 1.60, e' = 0.52
    assert res["touches"][0] == 1
    assert res["restitution"][0] == pytest.approx(e_want, rel=1e-3)
    assert res["duration"][0] == pytest.approx(tc_want, rel=1e-3)
    assert s["contacts"][0] == 0 and abs(s["velocity"][0, 1]) < 1e-12           # both ends, symmetric
    assert np.allclose(quat_axis_np(s["orientation"])[0], [0.0, 1.0, 0.0], atol=1e-12)
