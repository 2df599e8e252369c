"""No room for the run file (issue 23, item 1): a run whose writes fail for lack of space stops as for
SIGTERM with one line and exit 4, and every frame written before the fault stays readable.

Two real faults: a file-size limit (``RLIMIT_FSIZE``, EFBIG; any user can set it, so this test always
runs) and a full 3 MB tmpfs (ENOSPC; needs mount rights, skipped without them). The free-space
estimate is checked against the size of a real run file."""
import json
import os
import re
import resource
import shutil
import signal
import subprocess
import sys

import h5py
import numpy as np
import pytest

from taichi_dem.app.cli import main
from taichi_dem.io import latest_checkpoint

RUN = ["run", "bed", "--preset", "quick", "--set", "settle_time=2", "--set", "shake_time=0", "--frames-every",
       "0.002", "--checkpoint-every", "0.01", "--quiet"]
LINE = re.compile(r"taichi-dem: error: (disk full|file size limit reached) after frame (\d+) at t = ([0-9.e+-]+) s; "
                  r"(\d+) frames and the checkpoint at t = ([0-9.e+-]+) s are in (\S+)(.*); (.*) and "
                  r"`taichi-dem run --resume (\S+)`$")


def run_cli(args, preexec=None, timeout=300):
    env = dict(os.environ, TAICHI_DEM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "taichi_dem", *args], env=env, capture_output=True, text=True,
                          preexec_fn=preexec, timeout=timeout)


def one_line(err: str):
    """The single taichi-dem line of stderr (warnings and notes aside), parsed."""
    assert "Traceback" not in err and "Exception ignored" not in err, err
    errors = [ln for ln in err.splitlines() if ln.startswith("taichi-dem: error:")]
    assert len(errors) == 1, err
    m = LINE.match(errors[0])
    assert m, errors[0]
    return m


def frames_whole(path, k):
    """The file holds k frames, time strictly increasing, values finite (read by plain h5py)."""
    with h5py.File(path, "r") as f:
        t = f["frames/time"][()]
        assert len(t) == k and np.all(np.diff(t) > 0) and np.all(np.isfinite(t))
        for name in ("position", "orientation", "velocity", "angular_velocity"):
            assert f["frames"][name].shape[0] == k and np.all(np.isfinite(f["frames"][name][()])), name
        return t, latest_checkpoint(f)[1]


def test_file_size_limit_stops_the_run_with_one_line_and_keeps_every_frame(tmp_path):
    out = tmp_path / "limited.h5"

    def limit():            # a write past 1.5 MB fails with EFBIG (SIGXFSZ ignored, as a shell's ulimit -f)
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (1_500_000, 1_500_000))
    p = run_cli([*RUN, "--out", str(out)], preexec=limit)
    assert p.returncode == 4, p.stderr
    m = one_line(p.stderr)
    assert m.group(1) == "file size limit reached" and "ulimit -f" in m.group(8) and m.group(9) == str(out)
    k, t_k, t_ckpt = int(m.group(2)), float(m.group(3)), float(m.group(5))
    assert k == int(m.group(4)) >= 3 and "marked open for writing" in m.group(7)   # no room to close it
    assert not os.path.exists(str(out) + ".reserve")
    assert main(["repair", str(out), "--json"]) == 0          # the kill -9 case from here on
    t, ckpt = frames_whole(out, k)
    assert t[-1] == pytest.approx(t_k, rel=1e-5) and ckpt["time"] == pytest.approx(t_ckpt, rel=1e-5)
    assert t_ckpt <= t_k


def test_no_room_before_the_first_frame_is_one_line_and_leaves_no_file(tmp_path):
    """A limit below what the file needs before its first frame (the model, the reserve): the write fails
    while h5py frees a handle, before taichi-dem sees an error; h5py's report of it (a traceback through
    sys.excepthook and "Exception ignored in ... __dealloc__") is not printed, only the one line."""
    out = tmp_path / "early.h5"

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (700_000, 700_000))
    p = run_cli([*RUN, "--out", str(out)], preexec=limit)
    assert p.returncode == 4, p.stderr
    assert "Traceback" not in p.stderr and "Exception ignored" not in p.stderr, p.stderr
    errors = [ln for ln in p.stderr.splitlines() if ln.startswith("taichi-dem: error:")]
    assert errors == [f"taichi-dem: error: file size limit reached writing {out} before the first frame: nothing "
                      "kept; raise the file-size limit (ulimit -f) and run again"], p.stderr
    assert not os.path.exists(out) and not os.path.exists(str(out) + ".part")


@pytest.mark.slow        # a run to a full disk and a resume (~1 min here); the size-limit test always runs
def test_full_disk_keeps_final_checkpoint_closes_the_file_and_resumes(tmp_path):
    small = tmp_path / "small"
    small.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(small)],
                                           capture_output=True).returncode != 0:
        pytest.skip("mounting a 3 MB tmpfs is not permitted here (the file-size-limit test covers the fault)")
    try:
        out = small / "run.h5"
        p = run_cli([*RUN, "--out", str(out)])
        assert p.returncode == 4, p.stderr
        assert "will need up to" in p.stderr and "has 3 MiB free" in p.stderr   # warned before the run
        m = one_line(p.stderr)
        assert m.group(1) == "disk full" and m.group(7) == "" and m.group(8) == "free space"
        k, t_k, t_ckpt = int(m.group(2)), float(m.group(3)), float(m.group(5))
        t, ckpt = frames_whole(out, k)        # closed cleanly: plain h5py opens it
        assert t[-1] == pytest.approx(t_k, rel=1e-5)
        assert ckpt["time"] == pytest.approx(t_ckpt, rel=1e-5) == pytest.approx(t_k, rel=1e-5)  # the final state
        with h5py.File(out, "r") as f:
            assert json.loads(f.attrs["result"])["no_room"] == "disk full"
        moved = tmp_path / "moved.h5"
        shutil.copyfile(out, moved)
    finally:
        subprocess.run(["umount", str(small)], capture_output=True)
    p = run_cli(["run", "--resume", str(moved), "--duration", "0.004", "--quiet"])
    assert p.returncode == 0, p.stderr
    t2, ckpt2 = frames_whole(moved, k + 2)
    assert np.array_equal(t2[:k], t) and ckpt2["time"] == pytest.approx(t_ckpt + 0.004, rel=1e-5)


def test_free_space_estimate_bounds_a_real_file_and_warns(tmp_path, monkeypatch, capsys):
    """The estimate (frames x particles x bytes + checkpoints) is an upper bound of a real run file,
    within a factor 3 (frames are gzip-compressed in the file, counted uncompressed); with less free
    space than that, one warning before the run."""
    from taichi_dem.app import preflight

    out = tmp_path / "r.h5"
    seen = []
    real = preflight.warn_disk

    def spy(*a, **kw):
        seen.append(real(*a, **kw))
        return seen[-1]
    Usage = type(shutil.disk_usage("/"))
    monkeypatch.setattr(preflight, "warn_disk", spy)
    monkeypatch.setattr(preflight.shutil, "disk_usage", lambda d: Usage(10 ** 6, 10 ** 6 - 1000, 1000))
    assert main(["run", "bed", "--preset", "quick", "--set", "settle_time=0.02", "--set", "shake_time=0",
                 "--frames-every", "0.002", "--quiet", "--out", str(out)]) == 0
    (fe,) = seen
    actual = os.path.getsize(out)
    assert actual < fe["total"] < 3 * actual, (actual, fe)
    warn = [ln for ln in capsys.readouterr().err.splitlines() if "will need up to" in ln]
    assert len(warn) == 1 and "12 frames x 384 particles" in warn[0] and "1000 B free" in warn[0], warn
