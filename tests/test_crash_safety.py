"""Crash safety of real runs (issue 6, item 2): SIGINT/SIGTERM stop after the current step with a
final frame and checkpoint, and the run resumes from it; ``kill -9`` at random moments leaves a file
that opens with every frame written before it consistent."""
import os
import random
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from taichi_dem.io.runfile import latest_checkpoint, open_run

RUN = ["run", "bed", "--preset", "quick", "--set", "settle_time=2", "--set", "shake_time=0", "--frames-every",
       "0.002", "--checkpoint-every", "0.005", "--quiet"]


def _env():
    return dict(os.environ, TAICHI_DEM_THREADS="1")


def start(out, *args):
    return subprocess.Popen([sys.executable, "-m", "taichi_dem", *args, "--out", str(out)], env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def n_frames(path) -> int:
    try:
        with open_run(str(path)) as f:
            return int(f["frames/time"].shape[0])
    except (OSError, KeyError):
        return 0


def wait_frames(proc, path, k, timeout=60.0):
    t0 = time.monotonic()
    while n_frames(path) < k:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "no frames written"
        time.sleep(0.05)


def check_file(path, min_frames=1):
    """Every frame whose time is written is whole: time strictly increasing, values finite."""
    with open_run(str(path)) as f:
        fr = f["frames"]
        t = fr["time"][()]
        k = len(t)
        assert k >= min_frames and np.all(np.diff(t) > 0) and np.all(np.isfinite(t))
        for name in ("position", "orientation", "velocity", "angular_velocity", "alive", "container_offset"):
            assert fr[name].shape[0] >= k, name
            v = fr[name][:k]
            assert np.all(np.isfinite(v)) if v.dtype.kind == "f" else True, name
        assert fr["alive"][:k].all()
        assert np.allclose(np.linalg.norm(fr["orientation"][:k], axis=2), 1, atol=1e-5)
        assert np.all(fr["position"][:k, :, 2] > 0)
        slot, info = latest_checkpoint(f)
        assert info is not None            # both slots are whole before the first frame
        return k, (t[-1] if k else None), info


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_ends_with_final_frame_and_checkpoint_then_resumes(tmp_path, sig, code):
    out = tmp_path / "run.h5"
    p = start(out, *RUN)
    wait_frames(p, out, 3)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    lines = [ln for ln in err.splitlines() if ln.startswith("taichi-dem")]
    assert len(lines) == 1 and "interrupted by" in lines[0] and "--resume" in lines[0] and "Traceback" not in err
    with h5py.File(out, "r") as f:               # closed cleanly: opens without help
        t = f["frames/time"][()]
        slot, info = latest_checkpoint(f)
        assert info["time"] == t[-1]             # the final frame is the checkpoint's state
        assert f.attrs["result"]
    k, t_end, _ = check_file(out)
    if sig == signal.SIGTERM:
        r = subprocess.run([sys.executable, "-m", "taichi_dem", "run", "--resume", str(out), "--duration", "0.005",
                            "--quiet", "--json"], env=_env(), capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        k2, t2, info2 = check_file(out)
        assert k2 >= k + 2 and t2 == pytest.approx(t_end + 0.005, abs=1e-9)
        assert info2["time"] == pytest.approx(t_end + 0.005, abs=1e-9)


def test_resume_from_the_checkpoint_before_the_first_frame_writes_each_frame_once(tmp_path):
    """Killed after some frames but before its first periodic checkpoint, a run resumes from the pair of
    checkpoints taken at t = 0, before the frame at t = 0 was written: that frame (and the later ones)
    must be written once, not twice (frame times 0, 0, 0.002, ... before the fix)."""
    out = tmp_path / "early.h5"
    run = [a if a != "0.005" else "10" for a in RUN]        # no periodic checkpoint before the kill
    p = start(out, *run)
    wait_frames(p, out, 2)
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=60)
    with open_run(str(out)) as f:
        assert latest_checkpoint(f)[1]["time"] == 0.0 and f["frames/time"].shape[0] >= 2
    r = subprocess.run([sys.executable, "-m", "taichi_dem", "run", "--resume", str(out), "--duration", "0.004",
                        "--quiet"], env=_env(), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        assert np.allclose(f["frames/time"][()], [0.0, 0.002, 0.004], rtol=0, atol=1e-9)
        t = f["series/time"][()]
        assert np.all(np.diff(t) > 0) and t[0] == 0.0
    check_file(out, min_frames=3)


def test_kill_9_at_random_moments_leaves_readable_files(tmp_path):
    """Six kills, two runs at a time: one while the run sets itself up (no frame yet: no run file, or
    a readable one), five at random moments of the stepping (frames, checkpoints, flushes going on)."""
    seed = random.randrange(1 << 30)
    rnd = random.Random(seed)
    survived = []
    running = []
    try:
        for j in range(6):
            out = tmp_path / f"k{j}.h5"
            running.append((start(out, *RUN), out, j))
            if len(running) == 2 or j == 5:
                for p, out_, jj in running:
                    _kill_one(p, out_, jj, rnd, survived)
                running = []
    finally:
        for p, _, _ in running:
            if p.poll() is None:
                p.kill()
                p.communicate()
    assert len([s for s in survived if s[1] > 0]) >= 5, (seed, survived)
    print(f"kill -9 (seed {seed}): (run, frames, last frame time, checkpoint time) {survived}")
    # the last killed run resumes from its newest checkpoint, in place
    j, k, t_last, t_ck = survived[-1]
    out = tmp_path / f"k{j}.h5"
    r = subprocess.run([sys.executable, "-m", "taichi_dem", "run", "--resume", str(out), "--duration", "0.004",
                        "--quiet"], env=_env(), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, (seed, r.stderr)
    with h5py.File(out, "r") as f:               # repaired and closed cleanly
        assert f["frames/time"][-1] == pytest.approx(t_ck + 0.004, abs=1e-9)
    check_file(out)


def _kill_one(p, out, j, rnd, survived):
    if j == 0:
        time.sleep(rnd.uniform(0.2, 1.0))
    else:
        wait_frames(p, out, rnd.randint(1, 8), timeout=120)
        time.sleep(rnd.uniform(0.0, 0.3))
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=60)
    assert p.returncode == -signal.SIGKILL
    if j == 0 and not out.exists():
        return
    k, t_last, info = check_file(out, min_frames=0 if j == 0 else 1)
    survived.append((j, k, t_last and float(t_last), info["time"]))


def test_a_rows_time_reaches_the_file_only_in_a_flush_after_its_values(tmp_path, monkeypatch):
    """Within one flush HDF5 may write the datasets' new sizes in any order, so a kill -9 in the middle
    of a flush keeps any subset of them: CI once read 15 frame times and 14 orientation rows. No flush
    may lengthen a group's ``time`` together with another dataset of that group; values written beyond
    the time (a kill between the two flushes) are cut on reading."""
    from taichi_dem.io import RunWriter
    from taichi_dem.io.runfile import read_run
    from taichi_dem.engine.model import Particles

    sizes, together = {}, []
    flush = h5py.File.flush

    def checked_flush(f):
        now = {(g, k): ds.shape[0] for g in ("frames", "series") if g in f for k, ds in f[g].items()}
        grown = {key for key, n in now.items() if n > sizes.get(key, 0)}
        for g in ("frames", "series"):
            if (g, "time") in grown and any(key[0] == g and key[1] != "time" for key in grown):
                together.append(sorted(grown))
        sizes.update(now)
        return flush(f)

    monkeypatch.setattr(h5py.File, "flush", checked_flush)
    n = 5
    parts = Particles(position=np.zeros((n, 3)), radius=np.full(n, 0.01), half_shaft=0.0, density=1.0, species=0)
    path = tmp_path / "run.h5"
    w = RunWriter(str(path), scene="t", preset=None, config={}, particles=parts)
    w.write_series(0.0, {"kinetic_energy": 1.0, "top": 2.0})
    w.begin_swmr()
    rng = np.random.default_rng(1)
    for k in range(4):
        w.write_series(0.05 * (2 * k + 1), {"kinetic_energy": 1.0 + k, "top": 2.0})
        w.write_series(0.1 * (k + 1), {"kinetic_energy": 1.5 + k, "top": 2.0})
        w.write_frame(dict(time=0.1 * k, position=rng.normal(size=(n, 3)), orientation=np.tile([1.0, 0, 0, 0], (n, 1)),
                           velocity=np.zeros((n, 3)), angular_velocity=np.zeros((n, 3)), alive=np.ones(n, bool),
                           container_offset=np.zeros(3)))
    w.write_series(0.9, {"kinetic_energy": 9.0, "top": 2.0})    # values written, its time not yet
    w.f.flush()
    killed = tmp_path / "killed.h5"
    import shutil

    shutil.copy(path, killed)                                     # as a kill -9 here would leave it
    w.close()
    assert not together, together
    d = read_run(str(killed))
    assert len(d["series"]["time"]) == 9 and {len(v) for v in d["series"].values()} == {9}
    assert d["series"]["kinetic_energy"][-1] == 4.5 and len(d["frames"]["time"]) == 4
    d = read_run(str(path))                                       # closed: the last row's time is in
    assert d["series"]["time"][-1] == 0.9 and {len(v) for v in d["series"].values()} == {10}


def test_a_resumed_file_drops_the_earlier_segments_result(tmp_path):
    """A run stopped by SIGTERM writes its result (sim_time, doses so far); resumed and then killed, the
    file must not keep that result as if it were its end: the canister's dose figures took its sim_time
    and drew 5 doses of a file that held 17."""
    from taichi_dem.io import RunWriter
    from taichi_dem.engine.model import Particles

    n = 3
    parts = Particles(position=np.zeros((n, 3)), radius=np.full(n, 0.01), half_shaft=0.0, density=1.0, species=0)
    path = str(tmp_path / "run.h5")
    w = RunWriter(path, scene="t", preset=None, config={}, particles=parts)
    w.write_series(0.0, {"kinetic_energy": 1.0})
    w.set_attrs(result={"sim_time": 0.0, "interrupted": "SIGTERM"})
    w.close()
    w = RunWriter.reopen(path, after_time=0.0)
    w.close()
    with h5py.File(path, "r") as f:
        assert "result" not in f.attrs and f["series/time"].shape[0] == 1
