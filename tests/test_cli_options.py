"""Plain options that used to crash: --threads 0/-1/too many, a backend that is not here, `view` with a
display that does not answer, `analyze` of a file that is not a run. One line, exit 2, before Taichi starts."""
import os
import socket
import subprocess
import sys

import pytest

from taichi_dem.engine import runtime
from taichi_dem.engine.params import ParameterError
from taichi_dem.render import viewer


def cli(*args, cwd=None, **env):
    env = dict(os.environ, TAICHI_DEM_THREADS="1", **env)
    return subprocess.run([sys.executable, "-m", "taichi_dem", *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=300)


def one_error_line(p):
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    return lines[0]


@pytest.mark.parametrize("command", [["run", "impact"], ["bench", "--settle", "10", "--shake", "10"]])
@pytest.mark.parametrize("threads", ["0", "-1"])
def test_threads_below_one_refused_before_taichi_starts(command, threads, tmp_path):
    extra = ["--out", str(tmp_path / "x.h5")] if command[0] == "run" else []
    p = cli(*command, "--threads", threads, *extra)
    line = one_error_line(p)
    assert f"--threads {threads}" in line and ">= 1" in line
    assert "[Taichi]" not in p.stderr            # refused before ti.init
    assert os.listdir(tmp_path) == []            # no x.h5, no x.h5.part


def test_runtime_init_threads_zero_raises_value_error():
    with pytest.raises(ValueError, match="threads 0 must be >= 1"):
        runtime.init(threads=0)
    with pytest.raises(ValueError, match="whole number"):
        runtime.init(threads="two")


def test_threads_above_the_cores_are_capped_with_a_note():
    n, note = runtime.check_threads(runtime.cores() + 98)
    assert n == runtime.cores() and f"using {runtime.cores()}" in note
    assert runtime.check_threads(1) == (1, None) and runtime.check_threads(None) == (None, None)


def test_missing_backend_names_the_ones_here(monkeypatch):
    monkeypatch.setattr(runtime, "_supported", lambda a: a == "cpu")
    with pytest.raises(ParameterError, match=r"--arch vulkan: no vulkan backend .*available here: cpu$"):
        runtime.check_arch("vulkan")
    with pytest.raises(RuntimeError):             # the documented API exception still holds
        runtime.init(arch="cuda")


def test_arch_cuda_without_cuda_is_one_line_exit_2(tmp_path):
    if "cuda" in runtime.available_archs():
        pytest.skip("this machine has CUDA")
    line = one_error_line(cli("run", "impact", "--arch", "cuda", "--out", str(tmp_path / "x.h5")))
    assert "--arch cuda" in line and "available here: cpu" in line
    assert os.listdir(tmp_path) == []


def test_view_with_a_display_that_does_not_answer(tmp_path):
    free = next(n for n in range(90, 200) if not os.path.exists(f"/tmp/.X11-unix/X{n}"))
    assert "no display server answers at DISPLAY=:%d" % free in viewer.display_problem({"DISPLAY": f":{free}"})
    assert "neither" in viewer.display_problem({})
    run = tmp_path / "r.h5"
    run.write_bytes(b"")                          # refused before the file is read
    env = {k: v for k, v in os.environ.items() if k not in ("WAYLAND_DISPLAY",)}
    p = subprocess.run([sys.executable, "-m", "taichi_dem", "view", str(run)], capture_output=True, text=True,
                       env=dict(env, DISPLAY=f":{free}"), timeout=120)
    line = one_error_line(p)
    assert line.startswith(viewer.NEEDS) and f"DISPLAY=:{free}" in line


def test_view_sees_a_display_server_that_answers():
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]
    try:
        if port < 6000:
            pytest.skip("ephemeral port below X's 6000")
        assert viewer.display_problem({"DISPLAY": f"127.0.0.1:{port - 6000}"}) is None
    finally:
        srv.close()
    assert viewer.display_problem({"DISPLAY": f"127.0.0.1:{port - 6000}"}) is not None


def test_analyze_of_a_file_that_is_not_a_run_names_that_file(tmp_path):
    png = tmp_path / "phase.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64))
    line = one_error_line(cli("analyze", str(png)))
    assert str(png) in line and "not an HDF5 file" in line
    assert "/tmp/tmp" not in line.replace(str(tmp_path), "")


def test_no_warning_the_package_causes_itself(tmp_path):
    """The package sets TI_LOG_LEVEL on import; runtime.init overrode it ("Environment variable
    TI_LOG_LEVEL=warn overridden by ti.init argument" on every command). Also: --json is stdout alone."""
    import json

    env = {k: v for k, v in os.environ.items() if k != "TI_LOG_LEVEL"}
    p = subprocess.run([sys.executable, "-m", "taichi_dem", "run", "impact", "--out", str(tmp_path / "i.h5"),
                        "--json"], capture_output=True, text=True, env=dict(env, TAICHI_DEM_THREADS="1"),
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert "TI_LOG_LEVEL" not in p.stderr and "overridden" not in p.stderr, p.stderr
    assert json.loads(p.stdout)["scene"] == "impact"         # "[Taichi] Starting on arch=x64" not on stdout
    assert "[Taichi]" in p.stderr
