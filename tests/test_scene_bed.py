"""The ``bed`` scene's quick preset: a poured bed comes to rest with a random-packing density, then
the shaken floor feeds energy into it."""
import numpy as np
import pytest

from taichi_dem.app.runner import run_scene


def test_bed_quick_settles_then_shakes(ti_f32, tmp_path):
    """Poured, the bed packs as frictional spheres do; shaken at Gamma = 2, it is thrown off the floor and
    flies freely: while no sphere touches the floor its centre of mass decelerates at g (the side walls'
    friction aside: measured 9.75 m/s^2 over 52 ms), and the floor's kick, from rest to A omega at the
    start of the shaking, launches it at between the plate's speed at the IBBM take-off phase,
    A omega cos(asin(1/Gamma)), and the (1 + e) A omega of a rigid body's rebound (measured 0.344 m/s)."""
    import h5py

    out = tmp_path / "bed.h5"
    r = run_scene("bed", "quick", out=str(out), frames_every=0.002, progress=False)
    assert r["n_particles"] == 384
    # settled: random packing of frictional spheres, 0.55-0.64 (the peers find 0.58 on the full bed)
    assert 0.52 < r["settled_packing_fraction"] < 0.65
    assert r["packing_fraction"] < r["settled_packing_fraction"]     # shaking dilates the bed
    with h5py.File(out, "r") as f:
        t = f["frames/time"][()]
        m = f["particles/mass"][()]
        rad = f["particles/radius"][()]
        z = f["frames/position"][:, :, 2]
        vcm = (f["frames/velocity"][:, :, 2] * m).sum(axis=1) / m.sum()
        floor = f["frames/container_offset"][:, 2]
    shaking = t > 0.35 - 1e-9
    flying = shaking & ((z - rad).min(axis=1) > floor)                # no sphere on the floor
    runs = np.split(np.nonzero(flying)[0], np.nonzero(np.diff(np.nonzero(flying)[0]) > 1)[0] + 1)
    k = max(runs, key=len)
    assert len(k) >= 15, "the bed never left the floor for 30 ms"
    g_fit = -np.polyfit(t[k], vcm[k], 1)[0]
    assert g_fit == pytest.approx(9.81, rel=0.02)
    a_omega = 2 * 9.81 / (2 * np.pi * 12.5)
    v_max = vcm[shaking].max()
    assert a_omega * np.cos(np.arcsin(1 / 2.0)) < v_max < (1 + 0.6) * a_omega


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
