"""Damaged run files (issue 23, item 2): cut short (as an interrupted copy leaves them) at several
offsets, or with bytes overwritten in the middle. analyze, run --resume, show --config, export and
repair end in one line naming the file and the damage and exit 2, never a traceback (nor the
minutes an HDF5 SWMR reader spends retrying reads past the end); analyze and repair keep what reads,
and what they keep is the original's leading frames bit for bit; --resume says whether a
checkpoint survived."""
import shutil

import h5py
import numpy as np
import pytest

from taichi_dem.app.cli import main
from taichi_dem.engine import Simulation
from taichi_dem.io import RunWriter, latest_checkpoint
from taichi_dem.io.faults import cut_damage
from helpers import box_planes, model, particles

FRAMES = 40


@pytest.fixture(scope="module")
def snapshot(tmp_path_factory, request):
    """A run file as a run stopped while writing leaves it (a copy taken after frame 40 was flushed,
    as kill -9 then would), and the intact frames it holds."""
    from taichi_dem.engine import runtime

    runtime.ensure(precision="f32", threads=1)
    d = tmp_path_factory.mktemp("damage")
    rng = np.random.default_rng(3)
    pos = rng.uniform(0.01, 0.09, (200, 3))
    m = model(particles(pos, 0.002), planes=box_planes((0, 0, 0), (0.1, 0.1, 0.1)))
    sim = Simulation(m)
    path = str(d / "writing.h5")
    w = RunWriter(path, scene="bed", preset=None, config={}, particles=m.particles, xdmf=False)
    w.write_series(0.0, {"kinetic_energy": 0.0})
    w.write_checkpoint(sim, extra={})
    w.write_checkpoint(sim, extra={})
    w.begin_swmr()
    for k in range(FRAMES):
        sim.step(2)
        w.write_frame(sim.read())
        w.write_series(sim.time, {"kinetic_energy": float(k)})
        if k == 25:
            w.write_checkpoint(sim, extra={})
    snap = str(d / "snapshot.h5")
    shutil.copyfile(path, snap)
    w.close()
    with h5py.File(path, "r") as f:
        frames = {k: f["frames"][k][()] for k in f["frames"]}
    return snap, frames


def cli(capsys, *argv):
    rc = main(list(argv))
    cap = capsys.readouterr()
    lines = [ln for ln in cap.err.splitlines() if ln.startswith("taichi-dem") and ": note:" not in ln]
    return rc, lines, cap.out


def kept_frames_match(path, frames):
    """The repaired file opens with plain h5py; its frames are the original's first K, bit for bit."""
    with h5py.File(path, "r") as f:
        t = f["frames/time"][()]
        k = len(t)
        for name, a in frames.items():
            assert np.array_equal(f["frames"][name][()], a[:k]), name
        return k, latest_checkpoint(f)[1]


def chunk_offset(snap, k):
    """Where frame k's positions begin in the file (bytes)."""
    with h5py.File(snap, "r", swmr=True) as f:
        return f["frames/position"].id.get_chunk_info_by_coord((k, 0, 0)).byte_offset


@pytest.mark.parametrize("at", ["30%", 10, 20, 35])
def test_cut_file_one_line_exit_2_keeps_leading_frames(snapshot, tmp_path, capsys, at):
    """Cut at 30 % of the file (in the set-up and checkpoints) or in the middle of frame k's data."""
    snap, frames = snapshot
    bad = str(tmp_path / "cut.h5")
    shutil.copyfile(snap, bad)
    size = len(open(snap, "rb").read())
    with open(bad, "r+b") as fh:
        fh.truncate(int(0.3 * size) if at == "30%" else chunk_offset(snap, at) + 100)
    assert cut_damage(bad)
    for argv in (["show", bad, "--config"], ["export", bad, "--xdmf"], ["analyze", bad, "--no-plots"],
                 ["run", "--resume", bad]):
        rc, lines, _ = cli(capsys, *argv)
        assert rc == 2 and len(lines) == 1, (argv, lines)
        assert bad in lines[0] and "damaged" in lines[0] and "cut short" in lines[0], lines[0]
    resume_line = lines[0]
    rc, lines, _ = cli(capsys, "repair", bad)
    assert rc == 2 and len(lines) == 1 and "cut short" in lines[0] and bad + ".damaged" in lines[0]
    k, ckpt = kept_frames_match(bad, frames)
    assert f"{k} frames" in lines[0]
    if ckpt is None:
        assert "no checkpoint survived" in resume_line
    else:
        assert f"a checkpoint survived (t = {ckpt['time']:.6g} s)" in resume_line
    if at != "30%":       # SWMR writes each frame's metadata after its data: the frames before the cut survive
        assert at - 3 <= k <= at and ckpt is not None
    assert main(["analyze", bad, "--no-plots"]) == 0                    # the salvaged file is a run file


def test_overwritten_frame_one_line_exit_2_keeps_the_frames_before(snapshot, tmp_path, capsys):
    snap, frames = snapshot
    bad = str(tmp_path / "overwritten.h5")
    shutil.copyfile(snap, bad)
    with h5py.File(snap, "r", swmr=True) as f:           # where frame 20's positions lie in the file
        info = f["frames/position"].id.get_chunk_info_by_coord((20, 0, 0))
    with open(bad, "r+b") as fh:
        fh.seek(info.byte_offset + 8)
        fh.write(np.random.default_rng(0).integers(0, 256, min(4096, info.size - 8), dtype=np.uint8).tobytes())
    rc, lines, _ = cli(capsys, "repair", bad)       # repair reads every frame (analyze reads only the series)
    assert rc == 2 and len(lines) == 1 and bad in lines[0] and "damaged" in lines[0], lines
    assert "/frames/position from row 20 on" in lines[0] and "20 frames" in lines[0], lines
    k, ckpt = kept_frames_match(bad, frames)
    assert k == 20 and ckpt is not None


@pytest.mark.parametrize("where", [0.3, 0.5, 0.7])
def test_bytes_overwritten_anywhere_never_a_traceback(snapshot, tmp_path, capsys, where):
    """Bytes overwritten in the middle, wherever they land (metadata, a chunk, free space): exit 0
    where nothing that is read is hit, else 2 with one line."""
    snap, frames = snapshot
    bad = str(tmp_path / "scribbled.h5")
    shutil.copyfile(snap, bad)
    n = len(open(snap, "rb").read())
    with open(bad, "r+b") as fh:
        fh.seek(int(where * n))
        fh.write(np.random.default_rng(1).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    for argv in (["show", bad, "--config"], ["export", bad, "--xdmf"], ["analyze", bad, "--no-plots"],
                 ["repair", bad]):
        rc, lines, _ = cli(capsys, *argv)
        assert (rc == 0 and not lines) or (rc == 2 and len(lines) == 1 and bad in lines[0]), (argv, rc, lines)
