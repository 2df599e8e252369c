"""Conservation laws of the integrator and the contact law (f64, tolerances at rounding level)."""
import numpy as np
import pytest

from taichi_dem.scenes.builders import random_fill, random_orientations
from taichi_dem.engine.model import quat_axis_np, spherocylinder_inertia, spherocylinder_mass
from taichi_dem.engine.simulation import Simulation

from closed_forms import capsule_by_slices, rod_tipping_on_its_cap
from helpers import box_planes, model, particles


def momenta(sim):
    """Linear momentum and angular momentum about the origin, from the leapfrog velocities that the
    integrator advances (x_{n+1} with v_{n+1/2}): exactly conserved by a pair force applied at one
    common point."""
    s = sim.state.read()
    m = sim.model.particles.mass[:, None]
    p = np.sum(m * s["velocity_half"], axis=0)
    j = np.sum(np.cross(s["position"], m * s["velocity_half"]) + s["angular_momentum"], axis=0)
    return p, j


def test_colliding_rods_with_friction_conserve_momentum(ti_f64):
    # two rods and a sphere thrown at each other obliquely with spin: frictional, damped contacts
    pos = [[0.0, 0.0, 0.0], [0.022, 0.002, 0.001], [0.012, 0.018, 0.0]]
    axes = [[1.0, 0.2, 0.1], [0.3, 1.0, -0.2], [0, 0, 1]]
    vel = [[0.6, 0.1, 0.0], [-0.5, -0.2, 0.05], [0.0, -0.7, 0.1]]
    spin = [[0.0, 0.0, 30.0], [5.0, -20.0, 0.0], [10.0, 0.0, 0.0]]
    p = particles(pos, [0.004, 0.004, 0.005], [0.008, 0.01, 0.0], axes=axes, velocity=vel, angular_velocity=spin)
    sim = Simulation(model(p, e=0.5, mu=0.6, gravity=(0, 0, 0), domain=((-0.1,) * 3, (0.1,) * 3)))
    p0, j0 = momenta(sim)
    touched = 0
    for _ in range(1000):
        sim.step(10)
        touched += int(sim.read()["contacts"].sum() > 0)
        p1, j1 = momenta(sim)
        # rounding: momenta ~1e-3 kg m/s, f64 eps 1e-16, a few thousand operations
        assert np.allclose(p1, p0, rtol=0, atol=1e-15)
        assert np.allclose(j1, j0, rtol=0, atol=1e-16)
    assert touched > 10                       # they did collide
    e = sim.energies()
    assert e["kinetic"] < 0.5 * sum(0.5 * m * np.dot(v, v) for m, v in zip(sim.model.particles.mass, vel))


def test_elastic_rods_in_periodic_box_conserve_energy(ti_f64):
    rng = np.random.default_rng(11)
    n = 48
    radius = np.full(n, 0.003)
    half_shaft = np.where(np.arange(n) % 3 == 0, 0.0, 0.006)
    lo, hi = np.zeros(3), np.array([0.06, 0.06, 0.04])
    pos, q = random_fill(lo, hi, radius, half_shaft, rng, axes=random_orientations(n, rng))
    p = particles(pos, radius, half_shaft, velocity=rng.normal(scale=0.5, size=(n, 3)),
                  angular_velocity=rng.normal(scale=40.0, size=(n, 3)))
    p.orientation = q
    planes = box_planes(lo, hi)[4:]                      # floor and ceiling; x and y periodic
    sim = Simulation(model(p, e=1.0, mu=0.0, n=50, gravity=(0, 0, 0), planes=planes, periodic=(0.06, 0.06),
                           domain=(lo, hi)))
    e0 = sim.energies()["total"]
    rel = []
    contacts = 0
    for _ in range(200):
        sim.step(50)
        rel.append(sim.energies()["total"] / e0 - 1)
        contacts += int(sim.read()["contacts"].sum())
    rel = np.array(rel)
    assert sim.step_count == 10_000
    assert contacts > 100                 # plenty of collisions, rod-rod, rod-sphere and with the walls
    # drift: the trend between the first and last tenth of the run; leapfrog's energy error while a
    # contact is active is a bounded O((omega dt)^2) oscillation around it, checked separately
    drift = abs(rel[-20:].mean() - rel[:20].mean())
    assert drift < 1e-3
    assert np.abs(rel).max() < 5e-3


@pytest.mark.parametrize("r, h", [(0.004, 0.0), (0.004, 0.012), (0.00405, 0.00745), (0.001, 0.03)])
def test_spherocylinder_mass_and_inertia_match_a_sliced_capsule(r, h):
    """Eq 1.10 (model.py) against the capsule integrated slice by slice (closed_forms.py): a sphere,
    the thesis' rods (aspect 2.8) and a needle (aspect 31), where the shaft and cap terms dominate in turn."""
    m, ip, ia = capsule_by_slices(r, h, 1000.0)
    assert spherocylinder_mass(r, h, 1000.0) == pytest.approx(m, rel=1e-8)
    got_ip, got_ia = spherocylinder_inertia(r, h, 1000.0)
    assert got_ip == pytest.approx(ip, rel=1e-8) and got_ia == pytest.approx(ia, rel=1e-8)
    if h == 0.0:
        assert ip == pytest.approx(0.4 * m * r * r, rel=1e-8)      # the slices reproduce a solid sphere


def test_torque_free_rod_precesses_with_constant_momentum_and_energy(ti_f64):
    axis = np.array([0.0, 0.0, 1.0])
    omega = np.array([3.0, 0.0, 10.0])               # not along a principal axis
    p = particles([[0, 0, 0]], 0.004, 0.012, axes=[axis], angular_velocity=[omega])
    sim = Simulation(model(p, tc=1e-3, gravity=(0, 0, 0), domain=((-0.1,) * 3, (0.1,) * 3)))
    _, ip, ia = capsule_by_slices(0.004, 0.012, 1000.0)      # the reference, not eq 1.10's code
    L0 = ip * np.array([3.0, 0.0, 0.0]) + ia * np.array([0, 0, 10.0])
    e0 = sim.energies()["rotational"]
    assert e0 == pytest.approx(0.5 * (ip * 9 + ia * 100), rel=1e-8)
    # half a precession period: the axis has turned by pi about L
    sim.step(int(round(np.pi * ip / np.linalg.norm(L0) / sim.dt)))
    s = sim.read()
    assert np.allclose(s["angular_momentum"][0], L0, rtol=1e-8)
    assert sim.energies()["rotational"] == pytest.approx(e0, rel=1e-10)
    # the axis precesses about L at |L| / I_perp: the gyroscopic motion of a free symmetric top
    t = sim.time
    lhat = L0 / np.linalg.norm(L0)
    ang = np.linalg.norm(L0) / ip * t
    a0 = axis
    expect = (a0 * np.cos(ang) + np.cross(lhat, a0) * np.sin(ang) + lhat * np.dot(lhat, a0) * (1 - np.cos(ang)))
    got = quat_axis_np(s["orientation"])[0]
    assert np.allclose(got, expect, atol=1e-6)
    w = s["angular_velocity"][0]
    # omega has swung to the other side of L (gyroscopic motion), at the same magnitude
    assert np.degrees(np.arccos(np.dot(w, omega) / np.linalg.norm(w) / np.linalg.norm(omega))) > 20
    assert np.linalg.norm(w) == pytest.approx(np.linalg.norm(omega), rel=1e-9)


@pytest.mark.parametrize("precision", ["f32", "f64"])
def test_rod_lying_on_floor_stays_flat_and_still(precision, taichi_opts):
    from taichi_dem.engine import runtime

    runtime.ensure(precision=precision, **taichi_opts)
    r, h = 0.00405, 0.00745                          # D 8.1 mm, L 23 mm (thesis ch. 3)
    p = particles([[0.01, 0.0, r]], r, h, axes=[[1.0, 0.0, 0.0]], density=2450.0)
    planes = box_planes((-0.1, -0.1, 0.0), (0.1, 0.1, 0.1))[4:5]
    sim = Simulation(model(p, e=0.3, tc=4e-3, mu=0.5, n=20, planes=planes, domain=((-0.1,) * 3, (0.1,) * 3)),
                     steps_per_launch=5)
    sim.step(int(round(10.0 / sim.dt)))
    s = sim.read()
    ax = quat_axis_np(s["orientation"])[0]
    assert sim.time == pytest.approx(10.0)
    assert abs(ax[2]) < 1e-5                       # flat
    assert np.linalg.norm(s["position"][0, :2] - [0.01, 0.0]) < (1e-7 if precision == "f32" else 1e-12)
    # at rest to rounding: f32 resolves the rod's height only to ~3e-10 m, which the contact springs
    # (omega_0 ~ 1.6e3 1/s) turn into ~1e-6 m/s of jitter; f64 is 1e8 times finer
    assert np.linalg.norm(s["velocity"][0]) < (1e-5 if precision == "f32" else 1e-9)
    assert s["contacts"][0] == 2                   # one contact at each end (§1.2)
    # static overlap of each end: (m g / 2) / k_n, k_n = m (pi^2 + ln^2 e) / t_c^2
    m = sim.model.particles.mass[0]
    kn = m * (np.pi ** 2 + np.log(0.3) ** 2) / 4e-3 ** 2
    assert s["overlap"][0] == pytest.approx(m * 9.81 / 2 / kn, rel=1e-3)


@pytest.mark.parametrize("mu", [0.0, 0.1, 0.75])
def test_tilted_rod_on_the_floor_tips_over_its_rolling_cap_or_falls_straight(mu, ti_f64):
    """A rod (D 8.1 mm, L 23 mm) released from rest 30 deg off the vertical, its lower cap on the floor.
    Frictionless floor: no horizontal force, so the centre of mass falls straight down. Floor friction
    0.75 (more than the rod needs to hold; 0.3 holds too): the cap rolls without slipping,
    x = x0 + r (th - th0) + (lambda/2) sin th, z = r + (lambda/2) cos th, and Lagrange's equation
    J th'' + J'/2 th'^2 =
    m g (lambda/2) sin th with J = I_perp + m ((r + lambda/2 cos th)^2 + (lambda/2 sin th)^2) gives x(t)
    (agreement ~4e-5 with t_c 10 us). Friction 0.1 is too little: the cap slides back, the centre moves less."""
    r, h, th0 = 0.00405, 0.00745, np.radians(30.0)
    u = np.array([np.sin(th0), 0.0, np.cos(th0)])
    x0 = np.array([0.0, 0.0, r + h * np.cos(th0)])       # lower cap just touching z = 0
    p = particles([x0], r, h, axes=[u], density=2450.0)
    planes = box_planes((-0.1, -0.1, 0.0), (0.1, 0.1, 0.1))[4:5]
    sim = Simulation(model(p, e=0.3, tc=1e-5, mu=mu, n=20, planes=planes, domain=((-0.1,) * 3, (0.1,) * 3)))
    T = 0.012
    sim.step(int(round(T / sim.dt)))
    s = sim.read()
    dx = s["position"][0, 0] - x0[0]
    th = np.arccos(quat_axis_np(s["orientation"])[0, 2])
    assert th > th0 + 0.01                                    # it tipped over
    if mu == 0.0:
        assert abs(dx) < 1e-15 and s["velocity"][0, 0] == 0.0
        return
    m = sim.model.particles.mass[0]
    m_ref, i_perp, _ = capsule_by_slices(r, h, 2450.0)
    assert m == pytest.approx(m_ref, rel=1e-8)

    th_ref, x_ref = rod_tipping_on_its_cap(r, h, m, i_perp, th0, T, n=2000)     # RK4, dt = 6 us
    if mu == 0.1:
        assert 0.0 < dx < 0.5 * x_ref
        return
    assert dx == pytest.approx(x_ref, rel=1e-3) and th == pytest.approx(th_ref, abs=1e-5)
