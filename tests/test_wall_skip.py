"""The walls' skip (engine/motion.py add_wall_forces): a particle farther than 2 r from every plane and the
cylinder does not look at them until it and the container may have moved that far. It must change
nothing: runs with the skip and without (``WALL_SKIP`` False: every particle looks at every wall at every
step) are the same bit for bit, in a container that vibrates, has a cylinder, a disc (a plane with an
extent, which a particle beyond its rim may pass and come back over) and a gate (a plane that is gone
from a time on), for spheres and for rods (two shaft ends, each its own gap). Controls: the skip skips
(most particles hold a positive slack), and a skip that lets particles move 18 times their free distance
(20 times the slack it should keep) changes the run. And two cases where only the walls or a shaft's turn close the gap: spheres at rest
in zero gravity, met by a floor that rises 5 mm (the container's travel must use up the slack), and rods
spinning in place near the cylinder until their ends strike it (the shaft's turn must). Fast math is
off: with it LLVM may contract the two builds' sums differently."""
import numpy as np
import pytest

from taichi_dem.engine import motion, runtime
from taichi_dem.engine.model import ContactLaw, Cylinder, Model, Particles, Plane, Vibration
from taichi_dem.engine.simulation import Simulation
from scenes.builders import random_fill

R = 0.012         # m, the cylinder's radius


def _model(rods: bool):
    rng = np.random.default_rng(3)
    n = 120 if rods else 300
    radius = rng.uniform(0.0008, 0.0012, n)
    half = np.where(np.arange(n) % 2 == 0, 0.0015, 0.0) if rods else np.zeros(n)
    inside = lambda ends, r: bool(np.all(np.hypot(ends[:, 0], ends[:, 1]) < R - r - 1e-4))   # noqa: E731
    pos, quat = random_fill((-R, -R, 0.0135), (R, R, 0.034), radius, half, rng, inside=inside)
    parts = Particles(position=pos, radius=radius, half_shaft=half, density=1200.0, species=0,
                      orientation=quat, velocity=rng.normal(0.0, 0.05, (n, 3)))
    law = ContactLaw.uniform(1, 0.7, 2e-4, 0.4, share_wall_mass=rods)
    planes = [Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), True, "floor"),
              # a shelf of radius 6 mm at 12 mm, gone at 40 ms: beads above it fall past its rim, and drop
              # once it goes
              Plane((0.0, 0.0, 0.012), (0.0, 0.0, 1.0), True, "shelf", until=0.04, extent=0.006)]
    return Model(particles=parts, contact=law, dt=1e-5, planes=planes, cylinder=Cylinder((0.0, 0.0), R, True),
                 vibration=Vibration(frequency=60.0, peak_acceleration=3.0, start_time=0.01),
                 domain=((-0.02, -0.02, -0.01), (0.02, 0.02, 0.04)))


def _still_model():
    """Zero gravity, nothing moves but the rods' spin and, from 40 ms on, the container (A = 5 mm at
    10 Hz): rods (r 0.8 mm, half shaft 3 mm) at 9.5 mm from the axis, tangential, spinning at 20 rad/s
    about z, whose ends reach the cylinder after 24 ms (a turn of 27 degrees) while the container is at
    rest, so that only the shaft's turn uses up their slack; and spheres of 1 mm with their centres
    3.2-4.5 mm above the floor's rest height, which the rising floor strikes 47-52 ms in."""
    k = np.arange(6)
    phi = 2 * np.pi * k / 6
    rod_x = np.c_[9.5e-3 * np.cos(phi), 9.5e-3 * np.sin(phi), np.full(6, 0.02)]
    tang = np.c_[-np.sin(phi), np.cos(phi), np.zeros(6)]
    # the quaternion turning z onto the tangent: 90 degrees about the radial direction's perpendicular
    ax = np.cross([0.0, 0.0, 1.0], tang)
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    rod_q = np.c_[np.full(6, np.cos(np.pi / 4)), np.sin(np.pi / 4) * ax]
    g = np.linspace(-0.004, 0.004, 4)
    sx, sy = np.meshgrid(g, g)
    sph_x = np.c_[sx.ravel(), sy.ravel(), np.linspace(0.0032, 0.0045, 16)]
    n_s = len(sph_x)
    parts = Particles(position=np.r_[sph_x, rod_x], radius=np.r_[np.full(n_s, 0.001), np.full(6, 0.0008)],
                      half_shaft=np.r_[np.zeros(n_s), np.full(6, 0.003)], density=1200.0, species=0,
                      orientation=np.r_[np.tile([1.0, 0.0, 0.0, 0.0], (n_s, 1)), rod_q],
                      angular_velocity=np.r_[np.zeros((n_s, 3)), np.tile([0.0, 0.0, 20.0], (6, 1))])
    law = ContactLaw.uniform(1, 0.7, 2e-4, 0.4)
    return Model(particles=parts, contact=law, dt=1e-5, planes=[Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), True)],
                 cylinder=Cylinder((0.0, 0.0), R, True), gravity=(0.0, 0.0, 0.0),
                 vibration=Vibration(frequency=10.0, peak_acceleration=0.005 * (2 * np.pi * 10) ** 2 / 9.81,
                                     start_time=0.04),
                 domain=((-0.02, -0.02, -0.01), (0.02, 0.02, 0.04)))


def _run(monkeypatch, case, skip, safety=motion.WALL_SKIP_SAFETY):
    monkeypatch.setattr(motion, "WALL_SKIP", skip)
    monkeypatch.setattr(motion, "WALL_SKIP_SAFETY", safety)
    sim = Simulation(_still_model() if case == "still" else _model(case == "rods"))
    assert sim.wall_skip == skip
    skipping = []
    for n in (1, 999, 1000, 1000, 1000, 1000, 1000):
        sim.step(n)
        skipping.append(float(np.mean(sim.wall_slack.to_numpy() > 0)) if skip else 0.0)
    s = sim.read()
    return (s["position"], s["velocity"], s["angular_velocity"], sim.wall_xi.to_numpy()), skipping


@pytest.mark.parametrize("case", ["spheres", "rods", "still"])
def test_skipping_particles_far_from_the_walls_changes_nothing(monkeypatch, case):
    runtime.init(precision="f32", threads=1, fast_math=False)
    want, _ = _run(monkeypatch, case, False)
    got, skipping = _run(monkeypatch, case, True)
    for a, b in zip(want, got):
        assert np.array_equal(a, b)
    # the skip did skip: at first most particles are away from the walls (in "still", all), and as they
    # settle fewer
    assert np.mean(skipping) > 0.3 and skipping[0] > (0.99 if case == "still" else 0.5), skipping
    if case == "still":
        # the walls did reach them: every sphere was struck by the floor, every rod's end by the cylinder
        assert np.all(want[1][:16, 2] > 0.05) and np.all(np.hypot(want[0][16:, 0], want[0][16:, 1]) < 9.5e-3)
    if case == "spheres":
        # control: 18 times the free distance (20 times the slack) lets particles reach the walls unseen
        bad, _ = _run(monkeypatch, case, True, 18.0)
        assert not all(np.array_equal(a, b) for a, b in zip(want, bad))
