"""Checkpoint and resume (issue 6, items 1 and 4): complete state, bit-identical continuation,
neighbour stores of another capacity, particles leaving the domain and the mass balance."""
import h5py
import numpy as np
import pytest
import taichi as ti

from taichi_dem import scenes
from taichi_dem.engine import runtime
from taichi_dem.io.checkpoint import checkpoint_info, restore_checkpoint, save_checkpoint
from taichi_dem.io.runfile import RunWriter, latest_checkpoint, read_run
from taichi_dem.app import Progress, RunContext, run_scene

# bed quick: 384 spheres; 2000 steps of 1e-5 s, the floor shaking from t = 0.01 s
BED = {"settle_time": 0.01, "shake_time": 0.01}
FRAME_KEYS = ("time", "position", "orientation", "velocity", "angular_velocity", "alive", "container_offset")


def _same_run(a, b):
    for k in FRAME_KEYS:
        assert a["frames"][k].shape == b["frames"][k].shape, k
        assert np.array_equal(a["frames"][k], b["frames"][k]), k
    assert set(a["series"]) == set(b["series"])
    for k in a["series"]:
        assert np.array_equal(a["series"][k], b["series"][k], equal_nan=True), k


def test_resume_reproduces_the_uninterrupted_run_f64_one_thread(tmp_path):
    """Stopped at t = 8.5 ms (off the frame schedule) and resumed for 1150 steps, through the start of
    the shaking: every frame and series value equals the uninterrupted run's, bit for bit."""
    kw = dict(frames_every=0.005, series_every=0.0005, checkpoint_every=0.004, precision="f64", threads=1,
              progress=False)
    a = run_scene("bed", "quick", BED, out=str(tmp_path / "a.h5"), **kw)
    b1 = run_scene("bed", "quick", BED, duration=0.0085, out=str(tmp_path / "b.h5"), **kw)
    b = run_scene(resume=str(tmp_path / "b.h5"), duration=0.02 - 0.0085, threads=1, progress=False)
    assert a["steps"] == b["steps"] == 2000 and b["steps"] - b1["steps"] >= 1000
    assert b["resumed_from"] == pytest.approx(0.0085)
    ra, rb = read_run(str(tmp_path / "a.h5")), read_run(str(tmp_path / "b.h5"))
    # the first leg ended with a frame at its end, off the schedule; all the others are a's
    extra = ~np.isin(rb["frames"]["time"], ra["frames"]["time"])
    assert np.allclose(rb["frames"]["time"][extra], [0.0085], atol=1e-12)
    rb["frames"] = {k: v[~extra] for k, v in rb["frames"].items()}
    _same_run(ra, rb)
    assert len(ra["frames"]["time"]) == 5
    for k in ("kinetic_energy", "bed_top", "packing_fraction"):
        assert a[k] == b[k]
    # every run's series carry the mass balance
    s = rb["series"]
    assert np.all(s["mass_in"] == s["mass_inside"] + s["mass_out"]) and np.all(s["mass_out"] == 0)
    with h5py.File(tmp_path / "b.h5", "r") as f:
        slot, info = latest_checkpoint(f)
        assert info["step_count"] == 2000 and f.attrs["preset"] == "quick"


def _bed_sim(precision="f64", threads=1, **over):
    runtime.init(precision=precision, threads=threads)
    from taichi_dem.engine.simulation import Simulation

    sc = scenes.get("bed")
    v = sc.resolve("quick", {**BED, **over})
    return sc, v, (lambda **kw: Simulation(sc.build(v, np.random.default_rng(0)), **kw))


def _state_equal(a, b):
    sa, sb = a.state.read(), b.state.read()
    return all(np.array_equal(sa[k], sb[k]) for k in sa) and a.time == b.time and a.step_count == b.step_count


def test_restore_recreates_the_neighbour_store_and_new_fields_f32_two_threads(tmp_path):
    """576 spheres (parallel loops, 2 steps per launch), f32 on 2 threads: the restored simulation,
    stepped in other chunks (so other launches and rebuild moments), stays bit-identical."""
    from taichi_dem.engine.cells import NeighbourStore

    sc, v, new_sim = _bed_sim("f32", 2, n_x=6, n_z=16, box=0.05)
    a = new_sim(steps_per_launch=2)
    assert a.n == 576 and not a.serial and a.steps_per_launch == 2
    cap = a.nb.capacity + 8
    a.nb = NeighbourStore(a.n, cap, a.real)     # as after a capacity growth
    a.rebuild()
    a.state.probe = ti.field(ti.f32, shape=a.n)   # a field added later is saved too
    a.state.probe.from_numpy(np.arange(a.n, dtype=np.float32) * 0.5)
    a.step(600)
    rng = np.random.default_rng(7)
    rng.random(3)
    with h5py.File(tmp_path / "c.h5", "w", libver="latest") as f:
        save_checkpoint(a, f.create_group("ck"), rng_state=rng, config=v)
        assert checkpoint_info(f["ck"]) == {"step_count": 600, "time": a.time}
        assert {"xi", "idx", "rev", "count", "own_start"} <= set(f["ck/nb"]) and "wall_xi" in f["ck/sim"]
    b = new_sim(steps_per_launch=2)
    assert b.nb.capacity != cap
    b.state.probe = ti.field(ti.f32, shape=b.n)
    with h5py.File(tmp_path / "c.h5", "r") as f:
        r = restore_checkpoint(b, f["ck"])
    assert b.nb.capacity == cap and np.array_equal(b.state.probe.to_numpy(), a.state.probe.to_numpy())
    assert r["config"] == v
    g = np.random.default_rng()
    g.bit_generator.state = r["rng_state"]
    assert g.random() == rng.random()
    assert _state_equal(a, b)
    assert np.array_equal(a.nb.xi.to_numpy(), b.nb.xi.to_numpy())
    a.step(1000)
    for n in (3, 501, 496):
        b.step(n)
    assert _state_equal(a, b)
    assert np.array_equal(a.wall_xi.to_numpy(), b.wall_xi.to_numpy())


def test_particles_leaving_are_marked_and_mass_is_conserved(tmp_path):
    sc, v, new_sim = _bed_sim()
    sim = new_sim()
    p = sim.model.particles
    w = RunWriter(str(tmp_path / "m.h5"), scene="bed", preset="quick", config=v, particles=p, precision="f64")
    ctx = RunContext(sc, v, sim, w, 0.03, 0.005, 0.005, Progress(0.03, sim.n, enabled=False))
    ctx.write_frame()
    sim.step(200)
    pos = sim.state.pos.to_numpy()
    b = sim.state.buffer
    below = pos[b, 3].copy()
    below[2] = -2.5 * p.radius[3]                # beyond the floor by more than its radius
    pos[b, 3] = below
    pos[b, 7] = np.nan                           # non-finite
    pos[b, 11, 0] = -0.5 * p.radius[11]          # overlapping the x0 wall: still inside
    sim.state.pos.from_numpy(pos)
    rebuilds = sim.rebuilds
    ctx.write_frame()
    assert sim.rebuilds == rebuilds + 1
    alive = sim.state.alive.to_numpy().astype(bool)
    assert list(np.nonzero(~alive)[0]) == [3, 7]
    assert np.all(ctx.left_time[[3, 7]] == sim.time) and np.isnan(np.delete(ctx.left_time, [3, 7])).all()
    assert np.array_equal(ctx.left_position[3], below)
    m = ctx.mass_series()
    assert m["mass_in"] == pytest.approx(p.mass.sum(), rel=1e-15)
    assert m["mass_out"] == pytest.approx(p.mass[3] + p.mass[7], rel=1e-15)
    assert m["mass_inside"] + m["mass_out"] == pytest.approx(m["mass_in"], rel=1e-15)
    ctx.check_mass_balance()                     # exact, in rationals
    sim.step(300)                                # the run goes on without them (no NaN alarm)
    ctx.record_series()
    ctx.write_frame()
    assert not np.isnan(sim.read()["position"][alive]).any()
    w.close()
    r = read_run(str(tmp_path / "m.h5"))
    assert r["particles"]["left_time"][3] == pytest.approx(200 * sim.dt)
    assert np.isnan(np.delete(r["particles"]["left_time"], [3, 7])).all()
    assert r["frames"]["alive"][0].all() and not r["frames"]["alive"][-1][[3, 7]].any()
    assert r["series"]["mass_out"][-1] == m["mass_out"]
    w = RunWriter(str(tmp_path / "m2.h5"), scene="bed", preset="quick", config=v, particles=p, precision="f64")
    ctx.writer = w
    # removed on purpose (as a drive or the canister does): through ctx.remove, or behind the
    # runner's back, found at the next frame or the final check and recorded then
    ctx.remove([15])
    alive = sim.state.alive.to_numpy().astype(bool)
    alive[20] = False
    sim.state.alive.from_numpy(alive.astype(np.int32))
    ctx.check_mass_balance()
    assert np.all(ctx.left_time[[15, 20]] == sim.time)
    assert ctx.mass_series()["mass_out"] == pytest.approx(p.mass[[3, 7, 15, 20]].sum(), rel=1e-15)
    ctx.left_time[25] = 0.0                      # and catches a record for a particle still alive
    with pytest.raises(RuntimeError, match="bookkeeping"):
        ctx.check_mass_balance()
