"""The CPU's persistent step kernel (many steps per launch, workers separated by barriers, rebuilds
inside the launch) against the launch path (two parallel loops per step, rebuilds by the host):
the same per-particle code, so with the same rebuild moments the trajectories must agree bit for
bit, through neighbour-list rebuilds, periodic wrapping and a capacity growth in mid-run. Taichi
runs without fast math here: with it LLVM may reassociate one formula differently in two kernels
(seen for the rods' angular velocity after ~100 steps), which is rounding, not physics."""
import numpy as np
import pytest

from taichi_dem import scenes
from taichi_dem.engine import runtime


def _chunks(steps):
    """Uneven launches (1, 37, then 97 at a time): they end mid-way between rebuilds."""
    out = [1, 37]
    while sum(out) + 97 <= steps:
        out.append(97)
    return out + ([steps - sum(out)] if steps > sum(out) else [])


def _pair(scene, preset, over, precision, threads, steps, capacity=None):
    """The launch path and the persistent kernel in lockstep, compared (:func:`_assert_same`) after
    every launch. Returns both and how many of those moments, after the fourth rebuild, had loaded
    pair springs (the rods' contacts are sparse: a single final moment may have none)."""
    runtime.init(precision=precision, threads=threads, fast_math=False)
    from taichi_dem.engine.simulation import Simulation

    sc = scenes.get(scene)
    v = sc.resolve(preset, over)
    sims = []
    for persistent in (False, True):
        m = sc.build(v, np.random.default_rng(0))
        if capacity is not None:
            m.neighbour_capacity = capacity
        sim = Simulation(m, steps_per_launch=1, persistent=persistent)
        assert sim.persistent is persistent
        sims.append(sim)
    loaded = 0
    for k in _chunks(steps):
        for sim in sims:
            sim.step(k)
        if _assert_same(*sims) and sims[0].rebuilds >= 4:
            loaded += 1
    return sims[0], sims[1], loaded


def _assert_same(a, b):
    sa, sb = a.read(), b.read()
    for k in sa:
        assert np.array_equal(sa[k], sb[k]), k
    assert a.step_count == b.step_count and a.time == b.time
    assert a.rebuilds == b.rebuilds
    assert a.nb.pairs(a.nb_cur) == b.nb.pairs(b.nb_cur)
    # tangential springs of the owned pairs (slots past the count are unused)
    for s in (a, b):
        s._xi = s.nb.xi.to_numpy()[s.nb_cur]
        s._lo, s._hi = s.nb.own_start.to_numpy()[s.nb_cur], s.nb.count.to_numpy()[s.nb_cur]
    assert np.array_equal(a._lo, b._lo) and np.array_equal(a._hi, b._hi)
    for i in range(a.n):
        assert np.array_equal(a._xi[i, a._lo[i]:a._hi[i]], b._xi[i, b._lo[i]:b._hi[i]]), i
    assert np.array_equal(a.wall_xi.to_numpy(), b.wall_xi.to_numpy())
    return any(np.any(a._xi[i, a._lo[i]:a._hi[i]] != 0) for i in range(a.n))   # springs loaded


def _assert_plan(sim):
    """The pair pass's plan (persistent.py plan_direct_sums) against the lists, by brute force: one run per
    worker, in order, covering every particle once; ``sums_here`` exactly where all of a particle's lower
    neighbours (its pairs' owners) lie in its own run. With two workers the particles just past the cut
    have owners in both runs and take the gather."""
    c = sim.nb_cur
    idx, lo = sim.nb.idx.to_numpy()[c], sim.nb.own_start.to_numpy()[c]
    runs = sim.pair_range.to_numpy()
    assert sim.direct_sums and runs[0] == 0 and runs[-1] == sim.n and np.all(np.diff(runs) >= 0)
    assert len(runs) == sim.workers + 1
    start = runs[np.searchsorted(runs, np.arange(sim.n), side="right") - 1]
    want = np.array([lo[i] == 0 or idx[i, :lo[i]].min() >= start[i] for i in range(sim.n)])
    assert np.array_equal(sim.sums_here.to_numpy() == 1, want)
    assert want.all() == (sim.workers == 1)


@pytest.mark.parametrize("case", [
    # 576 spheres on two workers, f32: pouring, then the floor shaken from 50 ms
    ("bed", "quick", {"n_x": 6, "n_z": 16, "box": 0.05, "settle_time": 0.05, "shake_time": 0.03}, "f32", 2, 8000),
    # the same on one worker: the pair pass adds every body 2's share to its sums directly, no gather
    ("bed", "quick", {"n_x": 6, "n_z": 16, "box": 0.05, "settle_time": 0.05, "shake_time": 0.03}, "f32", 1, 8000),
    # 512 rods, periodic along x (positions wrapped inside the launch), two workers, f64; friction 0.25 and
    # restitution 0.9 (not the scene's 0.95 and 0.95), rods and walls: rods touch with loaded springs at
    # some of the launch ends, where those are compared
    ("rods_periodic", "quick", {"n_per_layer": 32, "n_layers": 16, "settle_time": 0.002, "friction": 0.25,
                                "wall_friction": 0.25, "restitution": 0.9}, "f64", 2, 3000),
    # 32 rods: one worker, no pool
    ("rods_periodic", "quick", {"settle_time": 0.002, "friction": 0.25, "wall_friction": 0.25, "restitution": 0.9},
     "f64", 2, 6000),
])
def test_persistent_kernel_equals_the_launch_path_bit_for_bit(case):
    scene, preset, over, precision, threads, steps = case
    a, b, loaded = _pair(scene, preset, over, precision, threads, steps)
    assert b.workers == (min(threads, 2) if b.n >= 512 else 1)
    _assert_plan(b)
    assert a.rebuilds >= 4                        # the lists were rebuilt inside the launches
    assert loaded >= 1                            # loaded springs were carried and compared
    v = b.read()["velocity"]
    assert np.all(np.isfinite(v)) and np.abs(v).max() > 1e-3    # something moved


def test_lists_outgrowing_the_store_mid_run_grow_and_keep_the_springs():
    """Room for 4 neighbours: the jittered lattice has none within the skin, the settling bed needs
    more after ~5 000 steps, so the persistent kernel stops, the host grows the store (lists and
    springs copied) and the run goes on exactly as the launch path's growth does."""
    over = {"n_x": 6, "n_z": 16, "box": 0.05, "settle_time": 0.06, "shake_time": 0.0}
    a, b, loaded = _pair("bed", "quick", over, "f32", 2, 7000, capacity=4)
    assert b.capacity_growths >= 1 and b.nb.capacity > 4
    assert a.capacity_growths == b.capacity_growths
    assert loaded >= 1


@pytest.mark.parametrize("steps_per_launch", [1, 4])
def test_queued_launches_equal_one_launch_at_a_time_bit_for_bit(steps_per_launch):
    """A GPU queues ``launch_batch`` launches before it reads the device once; the launches after the
    one that raises the rebuild flag must do nothing, so that the host rebuilds at the same step as when
    it reads the flag after every launch. Both on the CPU's launch path here: the same trajectory, the
    same rebuilds, to the bit."""
    runtime.init(precision="f32", threads=2, fast_math=False)
    from taichi_dem.engine.simulation import Simulation

    sc = scenes.get("bed")
    v = sc.resolve("quick", {"n_x": 6, "n_z": 16, "box": 0.05, "settle_time": 0.05, "shake_time": 0.03})
    out = []
    for batch in (1, 13):
        sim = Simulation(sc.build(v, np.random.default_rng(0)), steps_per_launch=steps_per_launch, persistent=False)
        sim.launch_batch = batch
        for k in (1, 37, 8000 - 38):
            sim.step(k)
        out.append(sim)
    a, b = out
    assert a.rebuilds >= 4
    assert _assert_same(a, b)                     # with loaded springs


def test_a_barrier_that_waits_too_long_stops_the_run_in_one_line(tmp_path):
    """A worker of the persistent kernel that waits at a barrier past its spin limit stops the launch:
    the run ends with exit code 3 and one line that says what to do, instead of spinning for ever.
    The limit is set so low here (20 spins: the other worker is still busy with its blocks) that the
    first barriers wait past it; the default (4e9 spins) is tens of seconds."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, TAICHI_DEM_BARRIER_SPINS="20", TAICHI_DEM_THREADS="2")   # 576 spheres: not serial
    r = subprocess.run([sys.executable, "-m", "taichi_dem", "run", "bed", "--preset", "quick", "--set", "n_z=36",
                        "--threads", "2", "--duration", "0.02", "--out", str(tmp_path / "b.h5"), "--quiet"],
                       env=env, capture_output=True, text=True, timeout=300)
    if "did not run the step workers concurrently" in r.stderr or (os.cpu_count() or 1) < 2:
        pytest.skip("the persistent kernel needs two workers running at once (launch path here)")
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("taichi-dem")]
    assert r.returncode == 3, r.stderr
    assert len(lines) == 1 and "did not all reach a barrier" in lines[0] and "--threads 1" in lines[0], r.stderr
    assert "Traceback" not in r.stderr
