"""``taichi-dem bench --profile`` times the phases of a step in kernels of their own
(:mod:`taichi_dem.engine.phases`). Its figures mean something only if those kernels run the step's
code: stepped phase by phase, a run must follow the launch path's trajectory bit for bit, through
rebuilds (fast math off, as in test_persistent.py), and the kernel profiler's records must be found
under each phase's name."""
import numpy as np
import pytest

from taichi_dem import scenes
from taichi_dem.engine import runtime


@pytest.mark.parametrize("scene", ["bed", "rods_periodic"])
def test_phase_by_phase_steps_follow_the_launch_path_bit_for_bit(scene):
    runtime.init(threads=1, fast_math=False, kernel_profiler=True)
    import taichi as ti
    from taichi_dem.engine.phases import kernel_seconds
    from taichi_dem.engine.simulation import Simulation

    sc = scenes.get(scene)
    v = sc.resolve("quick", {})
    sims = [Simulation(sc.build(v, np.random.default_rng(0)), steps_per_launch=1, persistent=False)
            for _ in range(2)]
    a, b = sims
    ti.profiler.clear_kernel_profiler_info()
    for _ in range(6):
        a.step(500)
        b.step_phases(500)
        sa, sb = a.read(), b.read()
        for key in sa:
            assert np.array_equal(sa[key], sb[key]), key
        assert (a.step_count, a.rebuilds) == (b.step_count, b.rebuilds)
    assert a.rebuilds >= 3, a.rebuilds
    spent = kernel_seconds()          # the profiler's records found under their phases' names
    assert spent["pairs"] > 0 and spent["motion"] > 0 and spent["rebuild"] > 0, spent


def test_profile_needs_the_launch_path():
    runtime.init(threads=1)
    from taichi_dem.engine.simulation import Simulation

    sc = scenes.get("bed")
    sim = Simulation(sc.build(sc.resolve("quick", {}), np.random.default_rng(0)), persistent=True)
    if sim.persistent:
        with pytest.raises(RuntimeError, match="launch path"):
            sim.step_phases(1)
