"""The Python API (taichi_dem.run, Simulation, open_run): behaviour against physics and the engine.

Tolerances are f32's: positions and forces to a few 1e-7 relative, and what depends on a settling
bed to its residual motion (stated at each check).
"""
import subprocess
import sys

import numpy as np
import pytest

import taichi_dem as td
from taichi_dem.engine import ContactLaw, Model, Particles, Plane

R = 0.005            # m
RHO = 1000.0         # kg/m^3
G = 9.81


def _model(pos, gravity=(0.0, 0.0, -G), floor=True, e=0.5, tc=1e-3, dt=5e-5, **kw):
    law = ContactLaw.uniform(1, restitution=e, contact_time=tc, friction=0.5)
    planes = [Plane((0, 0, 0), (0, 0, 1), moves=False, name="floor")] if floor else []
    return Model(particles=Particles(position=pos, radius=R, half_shaft=0.0, density=RHO, species=0, **kw),
                 contact=law, dt=dt, planes=planes, gravity=gravity)


@pytest.fixture
def threads(taichi_opts):
    return taichi_opts["threads"] or 1


def test_import_starts_no_taichi_and_facade_hides_the_kernels():
    out = subprocess.run([sys.executable, "-c", "import sys, taichi_dem; print('taichi' in sys.modules); "
                          "print(sorted(n for n in dir(taichi_dem.Simulation) if not n.startswith('_')))"],
                         capture_output=True, text=True, check=True).stdout.splitlines()
    assert out[0] == "False"            # the lazy names load nothing until used
    public = eval(out[1])
    assert "run" in public and "state" in public and "contacts" in public
    # none of the engine's kernels and funcs (pair_pass, rebuild, advance_particle, ...) in help()
    assert not {"pair_pass", "advance_particle", "rebuild", "wall_contact"} & set(public)
    assert len(public) < 30


def test_set_velocities_then_step_momentum_as_set(threads):
    """A free cloud (no gravity, no walls) given random velocities: after colliding for a while its
    momentum is what was set (pair forces are equal and opposite), to f32 rounding of the sums."""
    rng = np.random.default_rng(3)
    g = np.stack(np.meshgrid(*[np.arange(3)] * 3, indexing="ij"), -1).reshape(-1, 3)
    pos = g * 2.2 * R + rng.uniform(-0.05, 0.05, (27, 3)) * R
    sim = td.Simulation(_model(pos, gravity=(0.0, 0.0, 0.0), floor=False), threads=threads)
    v = rng.normal(0.0, 0.3, (27, 3))
    v -= v.mean(axis=0)                  # converging on the cloud's centre too: collisions
    v += [0.1, -0.05, 0.2]
    v -= 1.0 * (pos - pos.mean(axis=0)) / (2 * R)
    sim.set_state(velocity=v)
    s0 = sim.state()
    np.testing.assert_allclose(s0["velocity"], v, rtol=1e-6, atol=1e-7)
    p_set = (s0["mass"][:, None] * v).sum(axis=0)
    touched = 0
    for _ in range(20):
        sim.run(0.001)
        touched = max(touched, len(sim.contacts()["pairs"]))
    assert touched >= 5                   # it did collide
    p_now = (sim.state()["mass"][:, None] * sim.state()["velocity"]).sum(axis=0)
    m_total = s0["mass"].sum()
    np.testing.assert_allclose(p_now, p_set, atol=2e-6 * m_total)
    assert sim.time == pytest.approx(0.02, abs=1e-12)


def test_removed_particle_exerts_no_force_next_step(threads):
    """Two spheres resting in a column on the floor; the upper one (index 0: the owner of the pair) is
    removed. The lower one's next step changes its leapfrog velocity by exactly dt F / m with F the
    floor's force and gravity, no pair force (a stale pair result would add the upper one's weight),
    and forces() predicts that change. remove() does not rebuild the lists: the pair is still listed,
    and this fails when the engine's pair pass leaves a dead owner's last result to be gathered."""
    pos = [[0.0, 0.0, 3 * R], [0.0, 0.0, R]]
    sim = td.Simulation(_model(pos), threads=threads)
    sim.run(0.3)
    c = sim.contacts()
    assert c["pairs"].tolist() == [[0, 1]]
    sim.remove([0])
    assert len(sim.contacts()["pairs"]) == 0
    f = sim.forces()
    np.testing.assert_array_equal(f["pairs"], 0.0)
    m = sim.state()["mass"][1]
    vh0 = sim.engine.state.vhalf.to_numpy()[1].astype(float)
    sim.step(1)
    vh1 = sim.engine.state.vhalf.to_numpy()[1].astype(float)
    applied = m * (vh1 - vh0) / sim.dt
    # the floor still pushes up with about two weights (its spring is compressed): the step applies
    # that, less one weight of gravity, and nothing from the removed sphere (which would be -m g more)
    np.testing.assert_allclose(applied, f["total"][1], atol=1e-3 * m * G)
    assert applied[2] > 0.9 * m * G
    assert not sim.state()["alive"][0]


def test_contact_forces_of_a_resting_column_carry_the_weights(threads):
    """Three spheres at rest in a column: the pair below the top carries m g, the next 2 m g, the
    floor 3 m g; every total force ~ 0. Residual motion after 0.5 s of settling: 1e-3 relative."""
    pos = [[0.0, 0.0, R + 2 * k * R] for k in range(3)]
    sim = td.Simulation(_model(pos), threads=threads)
    sim.run(0.5)
    m = sim.state()["mass"][0]
    c = sim.contacts()
    by_pair = {tuple(p): fz for p, fz in zip(c["pairs"].tolist(), c["force"][:, 2])}
    assert set(by_pair) == {(0, 1), (1, 2)}
    assert by_pair[(1, 2)] == pytest.approx(m * G, rel=1e-3)     # force on the top sphere, upwards
    assert by_pair[(0, 1)] == pytest.approx(2 * m * G, rel=1e-3)
    ov = {tuple(p): o for p, o in zip(c["pairs"].tolist(), c["overlap"])}
    assert ov[(0, 1)] == pytest.approx(2 * ov[(1, 2)], rel=2e-3)    # linear springs of one stiffness
    np.testing.assert_allclose(c["point"][:, 2], [2 * R, 4 * R], atol=1e-2 * R)
    f = sim.forces()
    assert f["walls"][0, 2] == pytest.approx(3 * m * G, rel=1e-3)
    np.testing.assert_allclose(f["total"], 0.0, atol=1e-3 * m * G)
    np.testing.assert_allclose(f["contact"].sum(axis=0), [0.0, 0.0, 3 * m * G], rtol=1e-3)


def test_callback_every_n_steps_and_stop(threads):
    sim = td.Simulation(_model([[0.0, 0.0, 0.1]], floor=False), threads=threads)
    seen = []

    def cb(s):
        seen.append((s.step_count, s.state()["position"][0, 2]))
        return s.step_count >= 500        # end the run after the fifth call

    sim.every(100, cb)
    sim.run(1.0)
    assert [k for k, _ in seen] == [100, 200, 300, 400, 500]
    assert sim.step_count == 500 and sim.time == pytest.approx(500 * sim.dt)
    # free fall, leapfrog from rest: z_n = z_0 - g dt^2 n (n + 1) / 2, exact up to f32
    for k, z in seen:
        assert z == pytest.approx(0.1 - G * sim.dt ** 2 * k * (k + 1) / 2, abs=2e-7)


def test_add_particles_carries_the_state(threads):
    pos = [[0.0, 0.0, R], [4 * R, 0.0, R]]
    sim = td.Simulation(_model(pos), threads=threads)
    sim.run(0.1)
    before = sim.state()
    with pytest.raises(td.ParameterError, match="outside the container"):
        sim.add([[0.0, 0.0, -0.1]], R)
    idx = sim.add([[0.0, 0.0, 0.05]], R, velocity=[[0.0, 0.0, 0.5]])
    assert idx.tolist() == [2] and sim.n == 3
    after = sim.state()
    np.testing.assert_array_equal(after["position"][:2], before["position"])
    assert after["time"] == before["time"]
    sim.run(0.02)           # 400 steps: the new one flies, z = z0 + v0 t - g dt^2 n (n + 1) / 2
    n, dt = 400, sim.dt
    z = sim.state()["position"][2, 2]
    assert z == pytest.approx(0.05 + 0.5 * n * dt - G * dt ** 2 * n * (n + 1) / 2, abs=1e-6)


def test_run_and_open_run(tmp_path, threads):
    out = tmp_path / "impact.h5"
    result, run = td.run("impact", "quick", out=str(out), threads=threads, restitution=0.8)
    assert run.scene == "impact" and run.preset == "quick"
    assert run.config["restitution"] == 0.8
    assert run.result["steps"] == result["steps"]
    assert result["restitution_measured"] == pytest.approx(0.8, abs=0.02)   # the scene's own check
    assert run.run_config["set"] == {"restitution": 0.8}
    f = run.frame(-1)
    assert f["position"].shape == (1, 3) and f["time"] == pytest.approx(result["sim_time"])
    assert run.frames["position"].shape[0] == len(run) >= 2
    assert np.all(run.series["mass_in"] == run.particles["mass"].sum())
    again = td.open_run(str(out))
    np.testing.assert_array_equal(again.frames["position"], run.frames["position"])
    # no file: the run is read into memory and the temporary file removed
    result2, run2 = td.run("impact", "quick", threads=threads)
    assert run2.path is None and len(run2) == len(run2.frames["time"]) >= 2


def test_run_to_xarray_holds_the_frames_by_name(tmp_path, threads):
    """Run.to_xarray: every frame array under its name with the time and particle coordinates, the
    particle constants as coordinates, values as the run file's (h5py)."""
    xr = pytest.importorskip("xarray", reason="xarray is optional (pip install xarray)")
    import h5py

    out = tmp_path / "bed.h5"
    td.run("bed", "quick", out=str(out), threads=threads, duration=0.006, frames_every=0.002,
           settle_time=0.004, shake_time=0.002)
    ds = td.open_run(str(out)).to_xarray()
    assert isinstance(ds, xr.Dataset)
    with h5py.File(out, "r") as f:
        t = f["frames/time"][()]
        np.testing.assert_array_equal(ds["time"].values, t)
        assert len(t) >= 3
        for name in ("position", "velocity", "angular_velocity", "orientation", "alive", "container_offset"):
            np.testing.assert_array_equal(ds[name].values, f["frames"][name][()])
        assert ds["position"].dims == ("time", "particle", "xyz") and ds["orientation"].dims[-1] == "wxyz"
        np.testing.assert_array_equal(ds["radius"].values, f["particles/radius"][()])
        k = len(t) // 2
        np.testing.assert_array_equal(ds["position"].sel(time=t[k]).values, f["frames/position"][k])
    assert ds.attrs["scene"] == "bed" and ds.attrs["preset"] == "quick"


def test_contact_point_of_crossed_rods_is_between_their_closest_shaft_points(threads):
    """Two rods crossed at right angles, apart along z by 2R - 1e-5 m, the crossing 4 mm and 3 mm off
    their centres: the pair's common point is on the segment between the closest shaft points,
    R - ov/2 above the lower shaft (eq 1.7), not on the line of the centres (13 mm from it)."""
    from taichi_dem.engine.model import quat_from_axis_np
    h, ov, dx, dy = 0.01, 1e-5, 0.004, 0.003
    pos = [[0.0, 0.0, 0.0], [dx, dy, 2 * R - ov]]
    q = quat_from_axis_np(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    model = Model(particles=Particles(position=pos, radius=R, half_shaft=h, density=RHO, species=0, orientation=q),
                  contact=ContactLaw.uniform(1, restitution=0.5, contact_time=1e-3, friction=0.5), dt=5e-5,
                  planes=[], gravity=(0.0, 0.0, 0.0))
    sim = td.Simulation(model, threads=threads)
    c = sim.contacts()
    assert c["pairs"].tolist() == [[0, 1]]
    assert c["overlap"][0] == pytest.approx(ov, rel=1e-2)
    np.testing.assert_allclose(c["point"][0], [dx, 0.0, R - 0.5 * ov], atol=1e-7)
    assert c["force"][0, 2] > 0 and abs(c["force"][0, 0]) + abs(c["force"][0, 1]) < 1e-6 * c["force"][0, 2]
