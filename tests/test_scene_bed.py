"""The ``bed`` scene's quick preset: a poured bed comes to rest with a random-packing density, then
the shaken floor feeds energy into it."""
import numpy as np
import pytest

from taichi_dem.app.runner import run_scene


def test_bed_quick_settles_then_shakes(ti_f32):
    r = run_scene("bed", "quick", progress=False)
    assert r["n_particles"] == 384
    # settled: random packing of frictional spheres, 0.55-0.64 (the peers find 0.58 on the full bed)
    assert 0.52 < r["settled_packing_fraction"] < 0.65
    assert r["packing_fraction"] < r["settled_packing_fraction"]     # shaking dilates the bed
    # the floor at 2 g throws the bed: kinetic energy of the order of m (A omega)^2 / 2 at the end
    m_total = 384 * 2500 * np.pi * 0.005 ** 3 / 6
    a_omega = 2 * 9.81 / (2 * np.pi * 12.5)
    assert 1e-3 * 0.5 * m_total * a_omega ** 2 < r["kinetic_energy"] < 2 * 0.5 * m_total * a_omega ** 2


def test_kinetic_energy_at_0_1s_is_taken_at_0_1s(ti_f32, tmp_path):
    """An observable named for a time is the state at that time: a series sample is scheduled exactly
    there (the regular samples of this run, every 1.1 ms, miss 0.1 s), checked against stepping the
    same model 10 000 steps of 1e-5 s by hand."""
    import h5py

    from taichi_dem import scenes
    from taichi_dem.engine import Simulation

    over = {"settle_time": 0.09, "shake_time": 0.02}
    r = run_scene("bed", "quick", over, out=str(tmp_path / "b.h5"), progress=False)
    with h5py.File(tmp_path / "b.h5", "r") as f:
        t = f["series/time"][()]
        ek = f["series/kinetic_energy"][()]
    k = int(np.argmin(np.abs(t - 0.1)))
    assert abs(t[k] - 0.1) < 1e-9 and ek[k] == r["kinetic_energy_at_0.1s"]
    assert abs(t[np.argmin(np.abs(t - 0.09))] - 0.09) < 1e-9          # the end of the pour too
    assert np.all(np.diff(t) > 0)                                      # no sample twice
    scene = scenes.get("bed")
    values = scene.resolve("quick", over)
    sim = Simulation(scene.build(values, np.random.default_rng(0)))
    sim.step(10000)
    e = sim.energies()
    assert r["kinetic_energy_at_0.1s"] == pytest.approx(e["kinetic"] + e["rotational"], rel=1e-5)
