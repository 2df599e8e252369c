"""`taichi-dem repair` (issue 19): a run killed with kill -9 leaves its file marked "open for writing";
after repair plain h5py and the XDMF reader read every frame; commands opening such a file say so in
one line."""
import json
import shutil
import signal
import time

import h5py
import numpy as np
import pytest

from taichi_dem.app.cli import main
from taichi_dem.engine.model import Particles
from taichi_dem.io import RunWriter, is_marked_open
from taichi_dem.io.xdmf import sidecar_path
from test_crash_safety import RUN, start


def sidecar_frames(path) -> int:
    try:
        with open(sidecar_path(str(path))) as fh:
            return fh.read().count("<Time ")
    except OSError:
        return 0


def test_killed_run_repaired_opens_everywhere(tmp_path, capsys):
    out = tmp_path / "killed.h5"
    p = start(out, *RUN)
    t0 = time.monotonic()
    while sidecar_frames(out) < 3:
        assert p.poll() is None, p.communicate()
        assert time.monotonic() - t0 < 120, "no frames written"
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=60)
    listed = sidecar_frames(out)
    with pytest.raises(OSError, match="already open for write"):
        h5py.File(out, "r")
    assert is_marked_open(str(out))

    assert main(["analyze", str(out), "--no-plots", "--json"]) == 0   # any command: one line says so
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len([ln for ln in err if "open for writing" in ln]) == 1
    assert any(ln.startswith("taichi-dem: note:") and "taichi-dem repair" in ln for ln in err)

    assert main(["repair", str(out), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["cleared"] and not is_marked_open(str(out))
    with h5py.File(out, "r") as f:                              # plain h5py: every frame whole
        t = f["frames/time"][()]
        F = len(t)
        assert F == r["frames"] >= 3 and listed in (F, F - 1)  # the run's sidecar: its frames, or one fewer
        for name in ("position", "velocity", "angular_velocity", "orientation", "alive", "container_offset"):
            assert f["frames"][name].shape[0] == F
            assert np.all(np.isfinite(f["frames"][name][()].astype(float)))
        pos = f["frames/position"][()]
    vtk = pytest.importorskip("vtkmodules.vtkIOXdmf2", reason="VTK has the XDMF reader")
    from test_xdmf import read_xdmf

    assert vtk is not None
    frames = read_xdmf(sidecar_path(str(out)))               # rewritten by repair: every frame
    assert [tk for tk, _ in frames] == pytest.approx(list(t))
    for k, (_, g) in enumerate(frames):
        np.testing.assert_array_equal(g["particles"]["points"], pos[k])


def test_repair_drops_an_unfinished_frame(tmp_path, capsys):
    """A frame whose arrays were extended but whose time was never written (killed in between) goes."""
    n = 4
    parts = Particles(position=np.zeros((n, 3)), radius=np.full(n, 0.01), half_shaft=0.0, density=1.0, species=0)
    path = tmp_path / "live.h5"
    w = RunWriter(str(path), scene="t", preset=None, config={}, particles=parts)
    w.begin_swmr()
    rng = np.random.default_rng(0)
    for k in range(2):
        w.write_frame(dict(time=0.1 * k, position=rng.normal(size=(n, 3)), orientation=np.tile([1.0, 0, 0, 0], (n, 1)),
                           velocity=np.zeros((n, 3)), angular_velocity=np.zeros((n, 3)), alive=np.ones(n, bool),
                           container_offset=np.zeros(3)))
    w.f["frames/position"].resize(3, axis=0)                 # the third frame begun, its time not written
    w.f.flush()
    killed = tmp_path / "copy" / "killed.h5"
    killed.parent.mkdir()
    shutil.copy(path, killed)                                # as a kill -9 leaves it: still marked open
    w.close()
    assert is_marked_open(str(killed))
    assert main(["repair", str(killed)]) == 0
    line = capsys.readouterr().out.strip()
    assert "cleared the open-for-write mark" in line and "kept 2 frames" in line and "dropped 1 unfinished" in line
    with h5py.File(killed, "r") as f:
        assert f["frames/position"].shape[0] == 2 and len(f["frames/time"]) == 2


@pytest.mark.parametrize("make, msg", [(None, "no such"), (b"not hdf5", "not an HDF5 file")])
def test_repair_bad_input_is_one_line(make, msg, tmp_path, capsys):
    path = tmp_path / "x.h5"
    if make is not None:
        path.write_bytes(make)
    assert main(["repair", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0]
