"""Results are never changed without a word: a fresh default run name, `run --resume` of a finished run,
an earlier --render-every sequence, `render --out` on an existing file."""
import hashlib
import json
import os
import subprocess
import sys

import pytest

from taichi_dem.app.runner import RunComplete, run_scene
from taichi_dem.io import OutputExistsError

TINY = {"settle_time": 0.01, "shake_time": 0.01}


def cli(*args, cwd=None):
    env = dict(os.environ, TAICHI_DEM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "taichi_dem", *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=300)


def digest(path):
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


def test_without_out_a_second_run_gets_a_fresh_name(tmp_path):
    first = cli("run", "impact", "--set", "restitution=0.9", "--json", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    assert json.loads(first.stdout)["output"] == os.path.join("runs", "impact.h5")
    before = digest(tmp_path / "runs" / "impact.h5")
    second = cli("run", "impact", "--set", "restitution=0.9", "--json", cwd=tmp_path)
    assert second.returncode == 0, second.stderr
    assert json.loads(second.stdout)["output"] == os.path.join("runs", "impact-2.h5")
    assert "writing runs/impact-2.h5" in second.stderr
    assert digest(tmp_path / "runs" / "impact.h5") == before          # the first run untouched
    explicit = cli("run", "impact", "--out", "runs/impact.h5", cwd=tmp_path)
    assert explicit.returncode == 2 and "--overwrite" in explicit.stderr


def test_resume_of_a_finished_run_changes_nothing(ti_f32, tmp_path):
    out = str(tmp_path / "b.h5")
    done = run_scene("bed", "quick", TINY, out=out, progress=False)
    before = digest(out)
    with pytest.raises(RunComplete, match="already complete") as e:
        run_scene(resume=out, progress=False)
    assert e.value.result["sim_time"] == pytest.approx(done["sim_time"]) and digest(out) == before
    p = cli("run", "--resume", out, "--json")
    assert p.returncode == 0 and "already complete" in p.stderr, p.stderr
    assert json.loads(p.stdout)["wall_time"] == pytest.approx(done["wall_time"]) and digest(out) == before
    more = run_scene(resume=out, duration=0.005, progress=False)        # --duration still extends it
    assert more["sim_time"] == pytest.approx(0.025, abs=1e-6) and more["resumed_from"] == pytest.approx(0.02)


def test_render_every_overwrite_clears_the_earlier_sequence(ti_f32, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = "runs/seq.h5"
    r1 = run_scene("bed", "quick", TINY, out=out, progress=False, render_every=0.005)
    d = os.path.join("renders", "seq")                                  # named after the run file
    assert len(r1["renders"]) == 5 and all(p.startswith(d + os.sep) for p in r1["renders"])
    open(os.path.join(d, "notes.txt"), "w").write("mine")
    with pytest.raises(OutputExistsError, match="exists; pass --overwrite"):
        run_scene("bed", "quick", TINY, out=out, progress=False, render_every=0.01, overwrite=False)
    os.remove(out)                                                      # the run file gone, its images not
    with pytest.raises(OutputExistsError, match="5 images of an earlier run; pass --overwrite"):
        run_scene("bed", "quick", TINY, out=out, progress=False, render_every=0.01, overwrite=False)
    assert len(os.listdir(d)) == 11 and not os.path.exists(out)
    r2 = run_scene("bed", "quick", TINY, out=out, progress=False, render_every=0.01, overwrite=True)
    pngs = sorted(f for f in os.listdir(d) if f.endswith(".png"))
    assert pngs == [os.path.basename(p) for p in r2["renders"]] == [f"frame_{k:05d}.png" for k in range(3)]
    assert sorted(os.listdir(d)) == sorted(pngs + [p + ".json" for p in pngs] + ["notes.txt"])


def test_render_out_policy_is_runs(ti_f32, tmp_path):
    from taichi_dem.app.commands import cli_render

    run = str(tmp_path / "b.h5")
    run_scene("bed", "quick", {"settle_time": 0.005, "shake_time": 0.0}, out=run, progress=False)
    png = str(tmp_path / "b.png")
    assert cli_render([run, "--out", png, "--width", "64", "--height", "36"]) == 0
    before = digest(png)
    assert cli_render([run, "--out", png, "--width", "32", "--height", "18"]) == 2
    assert digest(png) == before
    assert cli_render([run, "--out", png, "--width", "32", "--height", "18", "--overwrite"]) == 0
    assert digest(png) != before


def test_an_existing_output_is_refused_before_the_model_is_built(tmp_path, monkeypatch):
    """A run to an existing file without --overwrite stops before the scene is built (the canister's
    48 000-bead fill took 111 s before the refusal came)."""
    from taichi_dem.app import preflight

    out = tmp_path / "x.h5"
    out.write_bytes(b"mine")
    monkeypatch.setattr(preflight, "build_model", lambda *a, **k: pytest.fail("the model was built first"))
    with pytest.raises(OutputExistsError, match="exists; pass --overwrite"):
        run_scene("bed", "quick", out=str(out), progress=False)
    assert out.read_bytes() == b"mine"
