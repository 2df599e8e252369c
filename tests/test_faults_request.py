"""Requests the machine cannot serve (issue 23, items 3 and 4): a run too big for its memory, an output
folder that takes no file, a run file another process writes. Each is refused in one line, exit 2,
before anything is compiled or allocated."""
import importlib
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from taichi_dem.app import preflight
from taichi_dem.app.cli import main
from taichi_dem.engine import Simulation, footprint, runtime
from taichi_dem.app.registry import as_registry

_Field = importlib.import_module("taichi.lang.field").Field


@pytest.fixture
def nothing_compiles(monkeypatch):
    """runtime.init fails the test: a refusal must come before Taichi starts."""
    def init(*a, **kw):
        raise AssertionError("runtime.init called: the refusal came too late")
    monkeypatch.setattr(runtime, "init", init)


def one_error(capsys):
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("taichi-dem")]
    assert len(err) == 1 and err[0].startswith("taichi-dem: error:"), err
    return err[0]


def field_bytes(sim) -> int:
    """Bytes of every Taichi field of a built Simulation (the brute-force reference)."""
    seen, total = set(), 0
    for obj in (sim, sim.state, sim.nb, sim.grid):
        for v in vars(obj).values():
            if isinstance(v, _Field) and id(v) not in seen:
                seen.add(id(v))
                per = int(np.prod([getattr(v, "n", 1), getattr(v, "m", 1)])) if hasattr(v, "n") else 1
                total += int(np.prod(v.shape or (1,))) * per * (8 if "64" in str(v.dtype) else 4)
    return total


@pytest.mark.parametrize("scene", ["bed", pytest.param("rods_box", marks=pytest.mark.slow)])
def test_estimate_matches_the_fields_a_simulation_allocates(ti_f32, scene):
    """footprint.of_model, from the model alone, within 3 % of the fields of the built Simulation
    (spheres with 16 slots; rods with 112 and two ends)."""
    sc = as_registry(None).get(scene)
    m = sc.build(sc.resolve("quick", {}), np.random.default_rng(0))
    est = footprint.of_model(m, "f32")
    actual = field_bytes(Simulation(m))
    assert est["fields"] == pytest.approx(actual, rel=0.03), (est, actual)


def test_too_big_a_bed_refused_before_its_arrays_exist(capsys, monkeypatch, nothing_compiles, tmp_path):
    built = []
    import scenes.bed as bed
    monkeypatch.setattr(bed, "jittered_lattice", lambda *a, **k: built.append(1) or pytest.fail("allocated"))
    rc = main(["run", "bed", "--set", "n_x=1000", "--set", "n_z=10000", "--set", "box=7.6",
               "--out", str(tmp_path / "big.h5")])
    line = one_error(capsys)
    assert rc == 2 and not built and not os.listdir(tmp_path)
    assert "10000000000 particles" in line and "TiB" in line and "available (MemAvailable)" in line, line


def test_model_too_big_for_what_is_available(capsys, monkeypatch, nothing_compiles, tmp_path):
    """A scene without count(): refused from its built model (NumPy only), both figures in the line."""
    monkeypatch.setattr(footprint, "host_available", lambda: 1000)
    rc = main(["run", "impact", "--preset", "quick", "--out", str(tmp_path / "x.h5")])
    line = one_error(capsys)
    assert rc == 2 and "impact: the run needs about" in line and "this machine has 1000 B available" in line


def test_cuda_device_memory_is_compared(monkeypatch):
    est = footprint.estimate(10 ** 6, arch="cuda")
    monkeypatch.setattr(footprint, "device_available", lambda arch: 10 ** 6)
    why = footprint.refusal(est, footprint.available("cuda"))
    assert why and "the cuda device has 977 KiB free" in why and "--arch cpu" in why
    assert footprint.refusal(est, dict(host=10 ** 12, device=10 ** 12)) is None


def test_show_prints_the_estimate(capsys):
    assert main(["show", "bed"]) == 0
    mem = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("memory:")]
    n = 12 * 12 * 78
    want = footprint.describe(footprint.estimate(n))
    assert len(mem) == 1 and want in mem[0] and "available" in mem[0]


def test_output_folder_not_writable(capsys, nothing_compiles):
    """/proc takes no new file, for root too (a chmod 555 folder does not stop root)."""
    if not os.path.isdir("/proc/self"):
        pytest.skip("no /proc here")
    rc = main(["run", "impact", "--preset", "quick", "--out", "/proc/self/taichi-dem-test/x.h5"])
    line = one_error(capsys)
    assert rc == 2 and "cannot write into /proc/self" in line and "--out" in line, line


def test_output_folder_read_only_mount(capsys, nothing_compiles, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    if os.geteuid() == 0:
        if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m,ro", "tmpfs", str(ro)],
                          capture_output=True).returncode != 0:
            pytest.skip("mounting a read-only tmpfs is not permitted here")
    else:
        ro.chmod(0o555)
    try:
        rc = main(["run", "impact", "--preset", "quick", "--out", str(ro / "x.h5")])
        line = one_error(capsys)
        assert rc == 2 and f"cannot write into {ro}" in line, line
    finally:
        if os.geteuid() == 0:
            subprocess.run(["umount", str(ro)], capture_output=True)
        else:
            ro.chmod(0o755)


def test_file_another_process_writes(capsys, tmp_path, nothing_compiles):
    path = tmp_path / "busy.h5"
    with h5py.File(path, "w") as f:
        f["x"] = np.arange(3)
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; f = open(sys.argv[1], 'r+b'); "
                               "print('open', flush=True); time.sleep(60)", str(path)], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline().strip() == "open"
        for argv in (["repair", str(path)], ["run", "--resume", str(path)],
                     ["run", "impact", "--preset", "quick", "--out", str(path), "--overwrite"]):
            rc = main(argv)
            line = one_error(capsys)
            assert rc == 2 and f"process {holder.pid}" in line and "open for writing" in line, (argv, line)
    finally:
        holder.kill()
        holder.wait()
    preflight.check_output(str(path), resume=True)       # free again: no refusal
