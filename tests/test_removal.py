"""Taking a particle out of the run between rebuilds (a sink does it inside a step; a caller may set
``state.alive``): its pairs stay in the neighbour lists until the next rebuild, and the pairs it owned
(it is the lower index) are gathered by its neighbours from its list slots. Those must carry no
force from the step before. Case: two bodies pressed together (overlap 1 % of D), no gravity, no
walls; body 0 is taken out, then one step: body 1 must move on at its velocity, unpushed (with the
stale force it gains 0.04 m/s, as much again as the step before). Spheres (the owner sums its share) and rods (the plain
gather) compile different gathers, so both."""
import numpy as np
import pytest

from taichi_dem.engine.simulation import Simulation

from helpers import model, particles


@pytest.mark.parametrize("shape", ["sphere", "rod"])
def test_a_particle_taken_out_between_rebuilds_pushes_no_one(ti_f64, shape):
    r, h = 0.002, (0.004 if shape == "rod" else 0.0)
    pos = [[0.0, 0.0, 0.0], [0.0, 0.0, 2 * r * 0.99]]
    p = particles(pos, r, h, axes=[[1, 0, 0], [1, 0, 0]] if h else None)
    sim = Simulation(model(p, e=0.6, tc=1e-4, gravity=(0.0, 0.0, 0.0), domain=((-0.02,) * 3, (0.02,) * 3)))
    sim.step(1)
    s = sim.read()
    assert s["velocity_half"][1, 2] > 1e-3              # the contact pushed: a force was there
    v1, l1 = s["velocity_half"][1].copy(), s["angular_momentum"][1].copy()
    alive = sim.state.alive.to_numpy()
    alive[0] = 0
    sim.state.alive.from_numpy(alive)                   # no rebuild
    rebuilds = sim.rebuilds
    sim.step(1)
    s = sim.read()
    assert sim.rebuilds == rebuilds                     # the lists still hold the pair
    assert np.array_equal(s["velocity_half"][1], v1)
    assert np.array_equal(s["angular_momentum"][1], l1)
