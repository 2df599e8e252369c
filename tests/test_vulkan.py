"""The Vulkan backend against the CPU: the same model stepped on both gives the same state.

Where no Vulkan device exists these tests are skipped with the reason; `.ci/run` installs Mesa's
software Vulkan (lavapipe, Debian ``mesa-vulkan-drivers``) where it can. Each run is a separate
process (``tests/backend_run.py``): Taichi runs one backend per process.

What is compared: the whole state after some thousand steps with contacts, rebuilds and the
vibrated container (the f32 phase of the container's motion, the launch path's queued launches,
parallel loops where the CPU serialises a small scene). Both backends evaluate the same f32
formulas, compiled by two compilers (LLVM for x64, SPIR-V through lavapipe's LLVM): rounding, not
physics, separates them, so positions must agree to 1e-5 m (a hundredth of the smallest radius
here) and the rebuild count within one. A wrong container phase moves the walls by up to the
amplitude (mm), a missed rebuild loses contacts: both are far outside this.
"""
from __future__ import annotations

import functools
import json
import os
import subprocess
import sys

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
RUNNER = os.path.join(HERE, "backend_run.py")
ROOT = os.path.dirname(HERE)


@functools.lru_cache(maxsize=None)
def backend_missing(arch: str, hint: str, timeout: int = 180) -> str | None:
    """Why Taichi cannot start ``arch`` here (it falls back to the CPU), or None. A separate process."""
    code = (f"import sys, taichi as ti; ti.init(arch=ti.{arch}, log_level=ti.ERROR); "
            f"sys.exit(0 if ti.lang.impl.current_cfg().arch == ti.{arch} else 3)")
    try:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return f"{arch} initialisation took over {timeout} s"
    return None if r.returncode == 0 else f"no {arch} device here{hint}"


def _vulkan_missing() -> str | None:
    return backend_missing("vulkan", " (Debian: apt-get install mesa-vulkan-drivers for Mesa's lavapipe)")


@pytest.fixture(scope="module")
def vulkan():
    reason = _vulkan_missing()
    if reason:
        pytest.skip(reason)


def _run(arch, scene, steps, out, sets=(), extra=()):
    cmd = [sys.executable, RUNNER, arch, scene, "quick", str(steps), str(out)]
    for s in sets:
        cmd += ["--set", s]
    r = subprocess.run(cmd + list(extra), capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    return dict(np.load(out))


def _assert_close(a, b, tol_x=1e-5):
    assert int(a["step_count"]) == int(b["step_count"])
    for s in (a, b):   # every pair's force reaches both bodies (a Vulkan bug once linked 3 per list)
        assert int(s["bad_reverse_links"]) == 0
        assert int(s["reverse_links"]) > 0 or len(s["position"]) == 1
    assert abs(int(a["rebuilds"]) - int(b["rebuilds"])) <= 1
    assert np.array_equal(a["alive"], b["alive"])
    np.testing.assert_array_equal(a["container_offset"], b["container_offset"])
    dx = np.abs(a["position"] - b["position"]).max()
    assert dx < tol_x, dx
    moved = np.abs(a["velocity"]).max()
    assert moved > 1e-2                      # the comparison is of a moving state
    return dx


# (scene, steps, --set values): contacts, rebuilds and, but for impact, the vibrated container
slow = pytest.mark.slow
CASES = [
    # rods landing on the floor and on each other (the rows of the lattice), no vibration yet: once the
    # floor throws the bed, a 3e-6 m difference in an overlap is a 7e-3 m/s difference in a launch
    pytest.param("rods_box", 1000, ("settle_time=0.02",), id="rods_box"),
    pytest.param("bed", 4000, ("settle_time=0.01",), id="bed"),            # 3000 steps shaken
    pytest.param("impact", 60, (), id="impact", marks=slow),
    pytest.param("rods_periodic", 500, (), id="rods_periodic", marks=slow),   # chaotic beyond: a 1e-9 m nudge grows to 1e-4 m by step 1700 on the CPU alone
    pytest.param("cereal_convection", 2000, (), id="cereal_convection", marks=slow),
    pytest.param("shape_segregation", 2000, (), id="shape_segregation", marks=slow),
    pytest.param("canister", 300, (), id="canister", marks=slow),
]


@pytest.mark.parametrize("scene,steps,sets", CASES)
def test_vulkan_steps_the_scene_as_the_cpu_does(vulkan, tmp_path, scene, steps, sets):
    a = _run("cpu", scene, steps, tmp_path / "cpu.npz", sets)
    b = _run("vulkan", scene, steps, tmp_path / "vk.npz", sets)
    assert bool(b["serial"]) is False and bool(b["persistent"]) is False   # the GPU's path ran
    _assert_close(a, b)


def test_checkpoints_resume_across_backends(vulkan, tmp_path):
    """A checkpoint written on the CPU resumes on Vulkan, and one written on Vulkan on the CPU
    (the backend's choices, serial loops and the CPU's persistent kernel, are not restored): both
    end where the CPU run without a break ends."""
    sets = ("settle_time=0.01",)
    full = _run("cpu", "bed", 4000, tmp_path / "full.npz", sets)
    _run("cpu", "bed", 4000, tmp_path / "a.npz", sets, ["--checkpoint-out", str(tmp_path / "cpu.h5"),
                                                          "--checkpoint-at", "2000"])
    on_vk = _run("vulkan", "bed", 4000, tmp_path / "b.npz", sets, ["--checkpoint-in", str(tmp_path / "cpu.h5")])
    _run("vulkan", "bed", 2000, tmp_path / "c.npz", sets, ["--checkpoint-out", str(tmp_path / "vk.h5"),
                                                            "--checkpoint-at", "2000"])
    on_cpu = _run("cpu", "bed", 4000, tmp_path / "d.npz", sets, ["--checkpoint-in", str(tmp_path / "vk.h5")])
    assert bool(on_vk["persistent"]) is False and bool(on_cpu["persistent"]) is True
    _assert_close(full, on_vk)
    _assert_close(full, on_cpu)


def test_impact_closed_form_on_vulkan(vulkan, tmp_path):
    """The CLI on Vulkan: the quick impact's restitution and contact time as on the CPU (to f32
    rounding) and as the linear law's closed form (e and t_c are its inputs)."""
    got = {}
    for arch in ("cpu", "vulkan"):
        r = subprocess.run([sys.executable, "-m", "taichi_dem", "run", "impact", "--preset", "quick", "--arch", arch,
                            "--out", str(tmp_path / f"{arch}.h5"), "--json", "--quiet"],
                           capture_output=True, text=True, timeout=600, cwd=ROOT)
        assert r.returncode == 0, r.stderr[-2000:]
        got[arch] = json.loads(r.stdout.strip().splitlines()[-1])
    c, v = got["cpu"], got["vulkan"]
    assert v["arch"] == "vulkan"
    for k in ("restitution_measured", "normal_restitution", "contact_duration"):
        assert v[k] == pytest.approx(c[k], rel=1e-5), k
    assert v["normal_restitution"] == pytest.approx(v["prescribed_restitution"], rel=2e-3)
    assert v["contact_duration"] == pytest.approx(v["prescribed_contact_time"], rel=2e-3)
