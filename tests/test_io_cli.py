"""HDF5 run file contract (SPEC §5) and the command line: JSON results and one-line errors."""
import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from taichi_dem.app.runner import run_scene


def cli(*args, cwd=None):
    env = dict(os.environ, TAICHI_DEM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "taichi_dem", *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=600)


def test_hdf5_contract(ti_f32, tmp_path):
    out = tmp_path / "run.h5"
    r = run_scene("bed", "quick", {"settle_time": 0.02, "shake_time": 0.01}, out=str(out), frames_every=0.01,
                  progress=False)
    with h5py.File(out, "r") as f:
        for k in ("format", "scene", "preset", "config", "version"):
            assert k in f.attrs
        assert f.attrs["format"] == "taichi-dem/1"
        assert f.attrs["scene"] == "bed" and f.attrs["preset"] == "quick"
        cfg = json.loads(f.attrs["config"])
        assert cfg["n_x"] == 4 and cfg["settle_time"] == 0.02
        n = r["n_particles"]
        for k in ("species", "radius", "half_shaft", "mass", "tag"):
            assert f["particles"][k].shape == (n,)
        nf = f["frames/time"].shape[0]
        assert nf == 4                                  # t = 0, 0.01, 0.02, 0.03 s
        assert np.allclose(f["frames/time"][()], [0, 0.01, 0.02, 0.03], atol=1e-9)
        shapes = {"position": (nf, n, 3), "orientation": (nf, n, 4), "velocity": (nf, n, 3),
                  "angular_velocity": (nf, n, 3), "alive": (nf, n), "container_offset": (nf, 3)}
        for k, shp in shapes.items():
            assert f["frames"][k].shape == shp, k
        assert f["series/time"].shape[0] >= 3
        for k in f["series"]:
            assert f["series"][k].shape == f["series/time"].shape
        # physics in the file: the mass is the spheres' (rho pi d^3 / 6) and they fall under gravity
        d = 2 * f["particles/radius"][()]
        assert np.allclose(f["particles/mass"][()], 2500 * np.pi * d ** 3 / 6, rtol=1e-6)
        z0 = f["frames/position"][0, :, 2]
        z1 = f["frames/position"][1, :, 2]
        assert np.median(z0 - z1) == pytest.approx(0.5 * 9.81 * 0.01 ** 2, rel=0.05)
        assert np.allclose(np.linalg.norm(f["frames/orientation"][-1], axis=1), 1, atol=1e-5)


def test_run_json_restitution_within_2_percent(tmp_path):
    p = cli("run", "impact", "--set", "restitution=0.6", "--json", "--out", str(tmp_path / "i.h5"))
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout.strip().splitlines()[-1])
    assert res["restitution_measured"] == pytest.approx(0.6, rel=0.02)
    for k in ("scene", "preset", "n_particles", "steps", "sim_time", "wall_time", "particle_steps_per_s", "output",
              "normal_restitution", "contact_duration", "max_overlap", "rebound_velocity", "rebound_angular_velocity"):
        assert k in res
    assert len(res["rebound_velocity"]) == 3
    with h5py.File(tmp_path / "i.h5", "r") as f:      # the drive's frame at the apex is the final one, once
        t = f["frames/time"][()]
        assert len(t) == 2 and t[0] == 0 and t[1] == pytest.approx(res["sim_time"], abs=1e-12)
    # never overwrite without --overwrite
    p = cli("run", "impact", "--out", str(tmp_path / "i.h5"))
    assert p.returncode == 2 and "--overwrite" in p.stderr


@pytest.mark.parametrize("args, words", [
    (["run", "impact", "--set", "bogus=1"], ["unknown parameter", "bogus"]),
    (["run", "impact", "--set", "diameter=-0.01"], ["diameter", "-0.01", "range"]),
    (["run", "bed", "--set", "dt=1e-4"], ["stability limit", "2e-05"]),
    (["run", "bed", "--set", "n_x=20"], ["do not fit", "box"]),
    (["run", "impact", "--set", "restitution=abc"], ["restitution", "type"]),
    (["run", "nosuchscene"], ["unknown scene"]),
])
def test_cli_errors_are_one_line_with_exit_2(args, words, tmp_path):
    p = cli(*args, "--out", str(tmp_path / "x.h5"))
    assert p.returncode == 2
    lines = [ln for ln in p.stderr.splitlines() if ln.startswith("taichi-dem")]
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    for w in words:
        assert w in lines[0]
    assert not (tmp_path / "x.h5").exists()


def test_particles_outside_the_container_are_refused():
    from taichi_dem.engine.model import Plane
    from taichi_dem.engine.params import ParameterError
    from helpers import particles, model

    p = particles([[0.0, 0.0, 0.01], [0.0, 0.0, -0.002]], 0.001)
    m = model(p, planes=[Plane((0, 0, 0), (0, 0, 1), False, "floor")])
    with pytest.raises(ParameterError, match="outside the container.*particle 1.*floor"):
        m.validate()


def test_list_and_show():
    p = cli("list")
    assert p.returncode == 0 and "impact" in p.stdout and "bed" in p.stdout
    p = cli("show", "impact", "--json")
    rows = json.loads(p.stdout.strip().splitlines()[-1])["parameters"]
    names = {r["name"] for r in rows}
    assert {"shape", "diameter", "length", "density", "restitution", "contact_time", "friction", "kt_over_kn",
            "drop_height", "speed", "incidence_deg", "spin", "tilt_deg", "target"} <= names
    assert all(r["unit"] for r in rows)


def test_output_into_a_closed_pipe_stops_quietly():
    """`taichi-dem list | head -0`: the reader is gone before anything is written; exit 1, no traceback."""
    env = dict(os.environ, TAICHI_DEM_THREADS="1")
    p = subprocess.Popen([sys.executable, "-m", "taichi_dem", "list"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, env=env)
    p.stdout.close()                           # before the interpreter has even imported the package
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 1
    assert "Traceback" not in err and "BrokenPipe" not in err


def test_live_particle_steps_counts_each_particle_until_it_left():
    """Four particles, a segment from t = 2 to 4 s of 100 steps: one still in (100), one left at 3 s
    (50), one before the segment (0), one at its end (100)."""
    from taichi_dem.app.context import live_particle_steps

    left = [np.nan, 3.0, 1.0, 4.0]
    assert live_particle_steps(left, 2.0, 4.0, 100) == pytest.approx(250.0, rel=1e-12)
    assert live_particle_steps([np.nan] * 4, 2.0, 4.0, 100) == 400.0
    assert live_particle_steps(left, 2.0, 2.0, 0) == 0.0
