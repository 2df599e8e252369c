"""`bench` says when it measured a bed that is still falling (spheres in free fall touch nothing, so a
short bench reported 4x the settled bed's rate)."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from taichi_dem.analysis.settling import free_fall_fraction, landing_time


def test_free_fall_fraction_hand_values():
    t, g = 0.05, 9.81
    vz = np.array([-g * t, -g * t * 1.04, -g * t * 0.94, 0.0, 0.3, -g * t])   # 3 within 5 %, 3 not
    assert free_fall_fraction(vz, t, g) == pytest.approx(0.5)
    assert free_fall_fraction(vz, 0.0, g) == 0.0
    assert landing_time(0.585, 9.81) == pytest.approx(np.sqrt(2 * 0.585 / 9.81))


def test_short_bench_warns_and_flags_its_json():
    env = dict(os.environ, TAICHI_DEM_THREADS="1")
    p = subprocess.run([sys.executable, "-m", "taichi_dem", "bench", "--settle", "300", "--shake", "300", "--json"],
                       capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    # 6 ms after the release no sphere of the lattice (lowest 7.5 mm above the floor) has landed
    assert r["settled"] is False and r["still_falling_fraction"] == 1.0
    assert r["landing_time"] == pytest.approx(np.sqrt(2 * (78 * 0.0075) / 9.81), rel=0.01)
    assert "warning: bench ended at t = 0.006 s with 100 % of the spheres still in free fall" in p.stderr


def test_the_fraction_falls_to_zero_when_the_quick_bed_has_landed(ti_f32):
    from taichi_dem import scenes
    from taichi_dem.engine import Simulation

    scene = scenes.get("bed")
    values = scene.resolve("quick", {})
    model = scene.build(values, np.random.default_rng(0))
    sim = Simulation(model)
    t_land = landing_time(float(model.particles.position[:, 2].max()))   # 0.19 s for 24 layers
    fractions = []
    for t in (0.02, 0.5 * t_land, 1.3 * t_land):
        sim.step(int(round((t - sim.time) / model.dt)))
        fractions.append(free_fall_fraction(sim.read()["velocity"][:, 2], sim.time))
    # at 20 ms the lowest layer (7.5 mm up, lands at 39 ms) still falls: all; half-way the top
    # layers; once the top layer could have reached the floor: none
    assert fractions[0] == 1.0 and 0.2 < fractions[1] < 0.9 and fractions[2] == 0.0


def test_bench_chunks_end_exactly_at_the_probe_steps():
    """The peers' probes at 0.1/0.2/0.4 s (steps 10 000, 20 000, 40 000 of 1e-5 s) are read where a chunk
    ends: the chunks must end there, not at the nearest 1000-step boundary after the first launch."""
    from taichi_dem.app.bench import chunks

    stops = {10000, 20000, 40000}
    for start in (1, 50, 64):
        ns = list(chunks(start, 40000, stops))
        ends = set(np.cumsum(ns) + start)
        assert stops <= ends and max(ns) <= 1000 and sum(ns) == 40000 - start
    assert list(chunks(5, 5, stops)) == [] and list(chunks(0, 2500, set(), 1000)) == [1000, 1000, 500]
