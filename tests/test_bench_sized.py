"""`bench --n N`: a packed bed of N spheres, in contact from the first steps (a falling lattice touches
nothing and costs a fraction of a packed bed's step: its rate would be no benchmark)."""
import os
import subprocess
import sys

import numpy as np
import pytest

from taichi_dem.app.bench_sized import JITTER, SPACING


def test_the_lattice_is_packed_without_overlaps():
    from taichi_dem.app.bench_sized import bed_values
    from taichi_dem.app.registry import as_registry
    v = bed_values(as_registry(None).get("bed"), 300)
    assert v["n_x"] == 7 and v["spread"] == 0.0
    assert v["diameter"] + 2 * np.sqrt(3) * JITTER < SPACING < v["diameter"] * 1.001


def test_layers_keep_the_depth_and_widen_the_bed():
    from taichi_dem.app.bench_sized import bed_values
    from taichi_dem.app.registry import as_registry
    bed = as_registry(None).get("bed")
    for n in (1000, 10_000, 1_000_000):
        v = bed_values(bed, n, layers=22)
        assert v["n_z"] == 22 and abs(v["n_x"] ** 2 * 22 - n) <= 22 * (2 * np.sqrt(n / 22) + 1)
        assert v["box"] == pytest.approx((v["n_x"] + 1) * SPACING)


def test_the_bench_floor_stays_still_past_the_bed_scenes_settle_time(ti_f32):
    """The bed scene shakes its floor after settle_time: a bench past 1 s had its spheres bouncing
    (rms 0.26 m/s, 0.03 contacts a sphere) before the bench set settle_time beyond any run."""
    from taichi_dem.app.bench_sized import run_bench_sized
    r = run_bench_sized(n=216, steps=2000, warmup=104_000, progress=False)
    assert r["sim_time"] > 1.05 and r["mean_contacts"] > 1.2
    assert r["rms_speed"] < 0.01


def test_the_bench_bed_is_packed_after_its_warmup(ti_f32):
    from taichi_dem.app.bench_sized import run_bench_sized
    r = run_bench_sized(n=216, steps=50, warmup=1000, progress=False)
    assert r["n_particles"] == 216 and r["finite"]
    # each sphere rests on the one below (a lattice wider apart, still falling after 10.5 ms, would
    # touch nothing: no contacts, and move at g t = 0.1 m/s): 2 contacts in a column of 6, less the
    # floor's, 5/3 in all
    assert r["mean_contacts"] > 1.2
    assert r["rms_speed"] < 0.1 * 9.81 * r["sim_time"]
    assert r["particle_steps_per_s"] > 0


@pytest.mark.parametrize("args,message", [
    (["--n", "3"], "--n must be >= 8"),
    (["--n", "100", "--scene", "bed"], "exclude each other"),
    (["--steps", "10"], "go with --n N or --scene S"),
    (["--profile"], "--profile goes with --n N or --scene S"),
    (["--n", "100", "--set", "gap_over_length=0.1"], "--set goes with --scene S"),
    (["--layers", "5"], "--layers goes with --n N"),
    (["--scene", "bed", "--layers", "5"], "--layers goes with --n N"),
    (["--n", "100", "--layers", "0"], "--layers must be between 1 and --n"),
])
def test_bench_refuses_in_one_line(args, message):
    env = dict(os.environ, TAICHI_DEM_THREADS="1")
    p = subprocess.run([sys.executable, "-m", "taichi_dem", "bench"] + args, capture_output=True, text=True,
                       env=env, timeout=120)
    assert p.returncode == 2
    lines = [l for l in p.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and message in lines[0]


def test_bench_profile_splits_the_step_into_its_phases():
    """`bench --profile`: the launch path with each phase its own kernel (test_phases.py checks it steps
    the same trajectory); the kernels' time per phase is found and is less than the whole."""
    env = dict(os.environ, TAICHI_DEM_THREADS="1")
    p = subprocess.run([sys.executable, "-m", "taichi_dem", "bench", "--scene", "bed", "--steps", "300", "--warmup",
                        "600", "--profile", "--json"], capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr
    import json
    r = json.loads(p.stdout)
    ph = r["phases"]
    assert set(ph) == {"pairs", "motion", "rebuild", "host"} and not r["persistent"]
    inside = sum(ph[k]["seconds"] for k in ("pairs", "motion", "rebuild"))
    assert ph["pairs"]["seconds"] > 0 and ph["motion"]["seconds"] > 0 and inside < r["wall_time"]
