"""The CUDA backend against the CPU (``pytest -m gpu``; skipped with the reason where no CUDA device
exists). The same comparisons as tests/test_vulkan.py, on the backend the GPU benchmarks use: the
launch path's queued launches and parallel loops, the f32 vibration phase, checkpoints across
backends, and the impact closed form through the CLI.

Not yet run on a CUDA device (none has been lent to the project): see docs/gpu.md.
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from test_vulkan import ROOT, _assert_close, _run, backend_missing

pytestmark = pytest.mark.gpu


@pytest.fixture(scope="module")
def cuda():
    reason = backend_missing("cuda", "", timeout=300)
    if reason:
        pytest.skip(reason)


@pytest.mark.parametrize("scene,steps,sets", [
    ("bed", 4000, ("settle_time=0.01",)),
    ("rods_box", 1000, ("settle_time=0.02",)),
    ("rods_periodic", 500, ()),
    ("canister", 300, ()),
])
def test_cuda_steps_the_scene_as_the_cpu_does(cuda, tmp_path, scene, steps, sets):
    a = _run("cpu", scene, steps, tmp_path / "cpu.npz", sets)
    b = _run("cuda", scene, steps, tmp_path / "gpu.npz", sets)
    assert bool(b["serial"]) is False and bool(b["persistent"]) is False
    _assert_close(a, b)


def test_checkpoints_resume_between_cpu_and_cuda(cuda, tmp_path):
    sets = ("settle_time=0.01",)
    full = _run("cpu", "bed", 4000, tmp_path / "full.npz", sets)
    _run("cpu", "bed", 4000, tmp_path / "a.npz", sets, ["--checkpoint-out", str(tmp_path / "cpu.h5"),
                                                          "--checkpoint-at", "2000"])
    on_gpu = _run("cuda", "bed", 4000, tmp_path / "b.npz", sets, ["--checkpoint-in", str(tmp_path / "cpu.h5")])
    _run("cuda", "bed", 2000, tmp_path / "c.npz", sets, ["--checkpoint-out", str(tmp_path / "gpu.h5"),
                                                          "--checkpoint-at", "2000"])
    on_cpu = _run("cpu", "bed", 4000, tmp_path / "d.npz", sets, ["--checkpoint-in", str(tmp_path / "gpu.h5")])
    _assert_close(full, on_gpu)
    _assert_close(full, on_cpu)


def test_impact_closed_form_on_cuda(cuda, tmp_path):
    got = {}
    for arch in ("cpu", "cuda"):
        r = subprocess.run([sys.executable, "-m", "taichi_dem", "run", "impact", "--preset", "quick", "--arch", arch,
                            "--out", str(tmp_path / f"{arch}.h5"), "--json", "--quiet"],
                           capture_output=True, text=True, timeout=600, cwd=ROOT)
        assert r.returncode == 0, r.stderr[-2000:]
        got[arch] = json.loads(r.stdout)
    c, g = got["cpu"], got["cuda"]
    for k in ("normal_restitution", "contact_duration"):
        assert g[k] == pytest.approx(c[k], rel=1e-5), k
    assert g["normal_restitution"] == pytest.approx(g["prescribed_restitution"], rel=2e-3)
    assert g["contact_duration"] == pytest.approx(g["prescribed_contact_time"], rel=2e-3)
