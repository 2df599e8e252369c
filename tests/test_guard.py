"""The run-time guard: runaway overlap or speed stops a run with a message naming particle and step."""
import numpy as np
import pytest

from taichi_dem.engine.simulation import RunawayError, Simulation

from helpers import model, particles


def test_deep_overlap_is_named(ti_f64):
    # particle 1 sits 0.6 diameters deep inside particle 0: no contact law can make sense of that
    p = particles([[0, 0, 0], [0.0004, 0, 0], [0.01, 0, 0]], 0.0005)
    sim = Simulation(model(p, gravity=(0, 0, 0), domain=((-0.02,) * 3, (0.02,) * 3)))
    with pytest.raises(RunawayError, match=r"runaway overlap at step 0 .*particle [01] overlaps by 0\.60"):
        sim.check_health()


def test_runaway_speed_is_named(ti_f64):
    v = np.zeros((3, 3))
    v[2] = [0, 0, 80.0]           # 80 m/s x dt 2e-6 s = 0.16 mm = 0.16 diameters per step
    p = particles([[0, 0, 0], [0.005, 0, 0], [0.01, 0, 0]], 0.0005, velocity=v)
    sim = Simulation(model(p, gravity=(0, 0, 0), domain=((-0.02,) * 3, (0.02,) * 3)))
    with pytest.raises(RunawayError, match=r"runaway kinetic energy at step 0 .*particle 2 moves 0\.16"):
        sim.check_health()
    with pytest.raises(RunawayError) as e:
        sim.check_health()
    assert "outside the model's domain" not in str(e.value)     # inside it: not said
    sim.check_health(max_step_fraction=0.2)     # within a looser limit: fine


def test_runaway_outside_the_domain_says_it_left(ti_f64):
    """A fast particle outside the model's domain (here 0.01 m below its floor) has left its container:
    the message says where, which a runaway inside the domain does not."""
    v = np.zeros((3, 3))
    v[2] = [0, 0, -80.0]
    p = particles([[0, 0, 0], [0.005, 0, 0], [0.01, 0, -0.03]], 0.0005, velocity=v)
    sim = Simulation(model(p, gravity=(0, 0, 0), domain=((-0.02,) * 3, (0.02,) * 3)))
    with pytest.raises(RunawayError, match=r"particle 2 moves .*outside the model's domain \(z = -0\.03 m, "
                                           r"below -0\.02 m\): it left through a gap"):
        sim.check_health()


def test_healthy_state_passes(ti_f64):
    p = particles([[0, 0, 0], [0.00099, 0, 0]], 0.0005, velocity=[[0.1, 0, 0], [0, 0, 0]])
    sim = Simulation(model(p, gravity=(0, 0, 0), domain=((-0.02,) * 3, (0.02,) * 3)))
    sim.step(10)
    sim.check_health()
