"""Rolling resistance (ContactLaw.rolling_friction: the constant directional torque of Ai et al. 2011,
their model A; LIGGGHTS' rolling_friction cdt) against closed forms."""
import math

import numpy as np
import pytest

from taichi_dem.engine import ParameterError, Simulation
from taichi_dem.engine.model import ContactLaw, Model, Plane

from helpers import particles


def _law(e, tc, mu, mu_r, **kw):
    return ContactLaw.uniform(1, e, tc, mu, rolling_friction=mu_r, **kw)


@pytest.mark.parametrize("mu_r", [0.0, 0.02, 0.05])
def test_a_sphere_rolling_on_a_floor_decelerates_at_five_sevenths_mu_r_g(ti_f64, mu_r):
    """A sphere (r 5 mm) rolling without slipping on a floor at 0.5 m/s: the torque mu_r m g r against
    its spin and the floor's friction give a = 5/7 mu_r g (I = 2/5 m r^2), until it stops; mu_r 0 rolls
    on at constant speed."""
    r, v0, tc = 0.005, 0.5, 1e-4
    g = 9.81
    kf = (math.pi ** 2 + math.log(0.5) ** 2) / tc ** 2
    z0 = r - g / kf                                       # resting overlap m g / k_n
    parts = particles([[0.0, 0.0, z0]], r, density=2500.0, velocity=[[v0, 0.0, 0.0]],
                      angular_velocity=[[0.0, v0 / r, 0.0]])
    m = Model(particles=parts, contact=_law(0.5, tc, 0.5, mu_r), dt=tc / 50,
              planes=[Plane((0, 0, 0), (0, 0, 1), False, "floor")], domain=((-1, -1, -0.1), (2, 1, 1)))
    sim = Simulation(m)
    sim.step(int(round(0.05 / sim.dt)))
    s0 = sim.read()
    sim.step(int(round(0.2 / sim.dt)))
    s1 = sim.read()
    a = (s1["velocity"][0, 0] - s0["velocity"][0, 0]) / 0.2
    assert a == pytest.approx(-5.0 / 7.0 * mu_r * g, abs=2e-3 * g * max(mu_r, 0.01))
    assert s1["angular_velocity"][0, 1] * r == pytest.approx(s1["velocity"][0, 0], rel=1e-3)   # still rolling


def test_it_stops_a_rolling_sphere_and_holds_it(ti_f64):
    """At 5/7 mu_r g a sphere from 0.2 m/s stops in 0.2 / (5/7 0.1 g) = 0.285 s and stays (the torque
    flips with the spin but leaves no drift)."""
    r, tc = 0.005, 1e-4
    parts = particles([[0.0, 0.0, r]], r, density=2500.0, velocity=[[0.2, 0.0, 0.0]],
                      angular_velocity=[[0.0, 0.2 / r, 0.0]])
    m = Model(particles=parts, contact=_law(0.5, tc, 0.5, 0.1), dt=tc / 50,
              planes=[Plane((0, 0, 0), (0, 0, 1), False, "floor")], domain=((-1, -1, -0.1), (2, 1, 1)))
    sim = Simulation(m)
    sim.step(int(round(0.4 / sim.dt)))
    x1 = sim.read()["position"][0, 0]
    sim.step(int(round(0.2 / sim.dt)))
    s = sim.read()
    assert x1 == pytest.approx(0.2 ** 2 / (2 * 5.0 / 7.0 * 0.1 * 9.81), rel=0.01)   # stopping distance
    assert abs(s["position"][0, 0] - x1) < 1e-6 and abs(s["velocity"][0, 0]) < 1e-4


def test_a_spinning_sphere_hitting_another_loses_mu_r_r_eff_times_the_normal_impulse(ti_f64):
    """Head-on impact along x at 0.2 m/s, e = 1 (no damping: the normal impulse is 2 m_eff v), no
    sliding friction, sphere 1 (r 3 mm) spinning at 200 rad/s about z, sphere 2 (r 5 mm) at rest: the
    rolling couple changes the spins by -/+ mu_r r_eff J / I, r_eff = r1 r2 / (r1 + r2). No gravity."""
    r1, r2, v, w0, mu_r, rho = 0.003, 0.005, 0.2, 200.0, 0.1, 2500.0
    parts = particles([[0.0, 0.0, 0.0], [r1 + r2 + 1e-4, 0.0, 0.0]], [r1, r2], density=rho,
                      velocity=[[v, 0, 0], [0, 0, 0]], angular_velocity=[[0, 0, w0], [0, 0, 0]])
    m = Model(particles=parts, contact=_law(1.0, 1e-4, 0.0, mu_r), dt=1e-6, gravity=(0.0, 0.0, 0.0),
              domain=((-1, -1, -1), (1, 1, 1)))
    sim = Simulation(m)
    sim.step(int(round(0.0015 / sim.dt)))
    s = sim.read()
    m1, m2 = (rho * 4 / 3 * math.pi * r ** 3 for r in (r1, r2))
    i1, i2 = 0.4 * m1 * r1 ** 2, 0.4 * m2 * r2 ** 2
    J = 2 * m1 * m2 / (m1 + m2) * v
    reff = r1 * r2 / (r1 + r2)
    assert s["velocity"][1, 0] == pytest.approx(2 * m1 / (m1 + m2) * v, rel=2e-3)     # the impact ended (e = 1)
    assert s["angular_velocity"][0, 2] - w0 == pytest.approx(-mu_r * reff * J / i1, rel=5e-3)
    assert s["angular_velocity"][1, 2] == pytest.approx(mu_r * reff * J / i2, rel=5e-3)
    assert np.allclose(s["angular_velocity"][:, :2], 0.0, atol=1e-12)


def test_rolling_resistance_is_refused_for_rods_and_turning_walls():
    from taichi_dem.engine.moving_walls import Coil, Rotation
    rods = particles([[0, 0, 0.01]], 0.001, half_shaft=0.004, axes=[[1, 0, 0]])
    with pytest.raises(ParameterError, match="spheres only"):
        Model(particles=rods, contact=_law(0.5, 1e-4, 0.5, 0.05), dt=2e-6).validate()
    coil = Coil(origin=(0, 0, 0), axis=(1, 0, 0), coil_radius=0.01, pitch=0.0095, length=0.1, wire_radius=0.001,
                rotation=Rotation(90.0))
    with pytest.raises(ParameterError, match="turning wall"):
        Model(particles=particles([[0.05, 0.0, 0.03]], 0.001), contact=_law(0.5, 1e-4, 0.5, 0.05), dt=2e-6,
              coils=[coil]).validate()
    with pytest.raises(ParameterError, match="rolling_friction"):
        _law(0.5, 1e-4, 0.5, -0.1).validate()
