"""Planes that move other than a floor shaken up and down (issue 18): a floor shaken sideways carries a
sphere by friction alone, and a side wall moving along its normal throws a sphere back with the
restitution taken relative to the wall."""
import math

import numpy as np
import pytest

from taichi_dem.engine.model import Plane, Vibration
from taichi_dem.engine.simulation import Simulation

from helpers import model, particles

G = 9.81


def test_sphere_on_a_sideways_shaken_floor_rolls_at_two_sevenths_of_it(ti_f64):
    """A floor moving as A sin(w t) along x under a sphere that does not slip: with I = 2/5 m R^2 the
    centre follows x0 + (2/7) A sin(w t) and the spin is omega_y = -(5/7) A w cos(w t) / R. The floor
    starts at speed A w, so the sphere starts rolling with it ((2/7) A w, -(5/7) A w / R; from rest it
    would slip for (2/7) A w / (mu g) = 4.5 ms first). Friction needed: (2/7) m a_max = 0.14 m g at
    Gamma = 0.5, below mu m g = 0.5 m g."""
    r, rho, tc = 0.003, 2500.0, 1e-4
    m = rho * 4 / 3 * math.pi * r ** 3
    kn = m * (math.pi ** 2 + math.log(0.6) ** 2) / tc ** 2
    z0 = r - m * G / kn                                   # at rest on the floor: no bounce
    vib = Vibration(frequency=10.0, peak_acceleration=0.5, direction=(1.0, 0.0, 0.0))
    A, w = vib.amplitude, 2 * math.pi * vib.frequency
    rolling = dict(velocity=[[2 / 7 * A * w, 0.0, 0.0]], angular_velocity=[[0.0, -5 / 7 * A * w / r, 0.0]])
    sim = Simulation(model(particles([[0.0, 0.0, z0]], r, density=rho, **rolling), e=0.6, tc=tc, mu=0.5, n=50,
                           gravity=(0.0, 0.0, -G), vibration=vib,
                           planes=[Plane((0, 0, 0), (0, 0, 1), True, "floor")],
                           domain=((-0.02, -0.02, -0.01), (0.02, 0.02, 0.02))))
    ts, xs, ws, zs = [], [], [], []
    for _ in range(80):                                   # two periods, 40 samples each
        sim.step(int(round(0.0025 / sim.dt)))
        s = sim.read()
        ts.append(sim.time)
        xs.append(s["position"][0, 0])
        ws.append(s["angular_velocity"][0, 1])
        zs.append(s["position"][0, 2])
    t, x, wy = np.array(ts), np.array(xs), np.array(ws)
    np.testing.assert_allclose(x, 2 / 7 * A * np.sin(w * t), rtol=0, atol=0.01 * 2 / 7 * A)
    np.testing.assert_allclose(wy, -5 / 7 * A * w * np.cos(w * t) / r, rtol=0, atol=0.01 * 5 / 7 * A * w / r)
    assert np.ptp(zs) < 1e-6                               # it stays on the floor


@pytest.mark.parametrize("e", [0.6, 0.9])
def test_side_wall_moving_along_its_normal_throws_back_relative_to_itself(ti_f64, e):
    """A wall x = 0 (normal +x) vibrating along x at 2 Hz, Gamma 1 (A = 62 mm, speed A w = 0.78 m/s at
    t = 0): it moves by < 0.1 % of its speed during the 0.1 ms contact, so the sphere leaves it with
    v' - V = -e (v - V), V the wall's speed at the touch. No gravity."""
    r, tc = 0.003, 1e-4
    vib = Vibration(frequency=2.0, peak_acceleration=1.0, direction=(1.0, 0.0, 0.0))
    A, w = vib.amplitude, 2 * math.pi * vib.frequency
    v_in = -0.5
    gap = 0.002
    # the wall starts at x = 0 moving at +A w; the sphere at r + gap moving at v_in: touch near t0
    t0 = gap / (A * w - v_in)
    sim = Simulation(model(particles([[r + gap, 0.0, 0.01]], r, velocity=[[v_in, 0.0, 0.0]]), e=e, tc=tc, mu=0.5,
                           n=100, gravity=(0.0, 0.0, 0.0), vibration=vib,
                           planes=[Plane((0, 0, 0), (1, 0, 0), True, "side")],
                           domain=((-0.1, -0.02, -0.01), (0.1, 0.02, 0.03))))
    sim.step(int(round((t0 + 3 * tc) / sim.dt)))
    s = sim.read()
    V = A * w * math.cos(w * t0)                          # the wall's speed at the touch (varies by 1e-5)
    v_out = s["velocity_half"][0, 0]
    assert v_out - V == pytest.approx(-e * (v_in - V), rel=3e-3)
    assert s["position"][0, 0] - r > A * math.sin(w * sim.time)     # it has left the wall
