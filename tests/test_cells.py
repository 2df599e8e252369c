"""Verlet lists from the cell list against brute force, for polydisperse rods and spheres,
with and without periodic x."""
import numpy as np
import pytest

from taichi_dem.scenes.builders import random_fill, random_orientations
from taichi_dem.engine.geometry import segment_distance_np
from taichi_dem.engine.model import quat_axis_np
from taichi_dem.engine.simulation import Simulation

from helpers import box_planes, model, particles


def make(periodic: bool, rng):
    n = 160
    radius = rng.uniform(0.002, 0.004, n)
    half_shaft = np.where(rng.random(n) < 0.5, 0.0, rng.uniform(0.001, 0.012, n))
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([0.08, 0.06, 0.06])
    pos, q = random_fill(lo, hi, radius, half_shaft, rng, axes=random_orientations(n, rng))
    # push some particles into overlap so that contacts exist
    pos[: n // 4] += rng.normal(scale=0.002, size=(n // 4, 3))
    p = particles(pos, radius, half_shaft)
    p.orientation = q
    planes = box_planes((-1, -1, -1), (1, 1, 1)) if not periodic else box_planes((-1, -1, -1), (1, 1, 1))[2:]
    return model(p, planes=planes, gravity=(0, 0, 0), periodic=(0.08 if periodic else None, None),
                 domain=(lo - 0.02, hi + 0.02), skin=0.001)


def brute_pairs(x, br, skin, period):
    d = x[:, None, :] - x[None, :, :]
    if period:
        d[..., 0] -= period * np.round(d[..., 0] / period)
    dist = np.linalg.norm(d, axis=2)
    reach = br[:, None] + br[None, :] + skin
    close = dist < reach
    margin = np.abs(dist - reach) < 1e-9 * reach     # rounding at the threshold: either answer is right
    i, j = np.nonzero(np.triu(close & ~margin, 1))
    ambiguous = {(a, b) for a, b in zip(*np.nonzero(np.triu(margin, 1)))}
    return set(zip(i.tolist(), j.tolist())), ambiguous


@pytest.mark.parametrize("periodic", [False, True])
def test_neighbour_lists_equal_brute_force(ti_f64, periodic):
    rng = np.random.default_rng(7 + periodic)
    m = make(periodic, rng)
    sim = Simulation(m)
    s = sim.read()
    x = s["position"]
    want, ambiguous = brute_pairs(x, m.particles.bounding_radius, sim.skin, 0.08 if periodic else None)
    got = sim.nb.pairs(sim.nb_cur)
    assert (got - ambiguous) == want
    if periodic:   # some pairs only exist through the periodic image
        assert any(abs(x[i, 0] - x[j, 0]) > 0.04 for i, j in want)

    # the contacts the step finds are exactly the overlapping shafts (brute force, segment distance)
    ax = quat_axis_np(s["orientation"]) * m.particles.half_shaft[:, None]
    r = m.particles.radius
    expect = np.zeros(len(x), int)
    for i, j in want:
        xj = x[j].copy()
        if periodic:
            xj[0] -= 0.08 * np.round((xj[0] - x[i, 0]) / 0.08)
        if segment_distance_np(x[i], ax[i], xj, ax[j]) < r[i] + r[j]:
            expect[i] += 1
            expect[j] += 1
    assert expect.sum() > 20
    sim.step(1)
    assert np.array_equal(sim.read()["contacts"], expect)


def test_capacity_overflow_grows_and_keeps_every_neighbour(ti_f64):
    rng = np.random.default_rng(3)
    m = make(False, rng)
    m.neighbour_capacity = 2          # far too small: must grow, never drop a neighbour
    sim = Simulation(m)
    assert sim.capacity_growths >= 1 and sim.nb.capacity > 2
    want, amb = brute_pairs(sim.read()["position"], m.particles.bounding_radius, sim.skin, None)
    assert sim.nb.pairs(sim.nb_cur) - amb == want


def brute_pairs_xy(x, br, skin, period):
    d = x[:, None, :] - x[None, :, :]
    for k in range(2):
        if period[k]:
            d[..., k] -= period[k] * np.round(d[..., k] / period[k])
    dist = np.linalg.norm(d, axis=2)
    reach = br[:, None] + br[None, :] + skin
    margin = np.abs(dist - reach) < 1e-9 * reach
    i, j = np.nonzero(np.triu((dist < reach) & ~margin, 1))
    return set(zip(i.tolist(), j.tolist())), {(a, b) for a, b in zip(*np.nonzero(np.triu(margin, 1)))}


@pytest.mark.parametrize("period_y", [None, 0.012, 0.006])
def test_lists_of_a_3_to_1_mix_equal_brute_force(ti_f64, period_y):
    """A mix of radii 0.5-1.5 mm (the canister's 3:1): its lists are those of brute force, periodic x
    of 14 cells, and y of 3 cells, or of 1, where a particle visits the one cell of the axis once."""
    rng = np.random.default_rng(11)
    n = 700
    radius = rng.choice([0.0005, 0.001, 0.0015], n)
    lo, hi = np.zeros(3), np.array([0.05, period_y or 0.012, 0.03])
    pos = rng.uniform(lo + 0.0015, hi - 0.0015, (n, 3))           # overlaps allowed: only the lists are read
    planes = box_planes((-1, -1, -0.01), (1, 1, 0.04))[4:] + ([] if period_y else box_planes((0, -0.01, 0),
                                                                                              (0, 0.022, 0))[2:4])
    m = model(particles(pos, radius), planes=planes, gravity=(0, 0, 0), periodic=(0.05, period_y),
              domain=(lo - 0.01, hi + 0.01), skin=0.0004)
    sim = Simulation(m)
    if period_y == 0.006:
        assert sim.grid.dims[1] == 1 and sim.grid.offsets[1] == (0, 1)
    x = sim.read()["position"]
    want, ambiguous = brute_pairs_xy(x, m.particles.bounding_radius, sim.skin, (0.05, period_y))
    got = sim.nb.pairs(sim.nb_cur)
    assert len(want) > 600 and (got - ambiguous) == want
