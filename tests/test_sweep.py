"""``taichi-dem sweep``: the cases of a cross product, the tables against the runs, no work lost when the
sweep or one of its Dask workers is killed, failed cases as rows, bad input in one line."""
import csv
import json
import os
import signal
import subprocess
import sys
import time
import warnings

import h5py
import numpy as np
import pytest

from taichi_dem.app.cli import main
from taichi_dem.app.sweep_plan import TIMING, parse_seeds, plan
from taichi_dem.io import latest_checkpoint, open_run
from taichi_dem.scenes import get

# a small bed (4 x 4 x 8 = 128 spheres) poured for 0.1 s: 10 000 steps, checkpoints every 0.01 s
BED = ["bed", "--preset", "quick", "--set", "n_z=8", "--duration", "0.1"]


def cli(*args, wait=True, stderr=None):
    env = dict(os.environ, TAICHI_DEM_THREADS="1")
    cmd = [sys.executable, "-m", "taichi_dem", *args]
    if not wait:
        return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=stderr, text=True)
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def without_timing(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def frames(path):
    with h5py.File(path, "r") as f:
        return {k: f["frames"][k][()] for k in f["frames"]}, {k: f["series"][k][()] for k in f["series"]}


def assert_same_runs(path, ref):
    (fa, sa), (fb, sb) = frames(path), frames(ref)
    assert sorted(fa) == sorted(fb) and sorted(sa) == sorted(sb)
    assert len(fa["time"]) > 5
    for k in fa:
        assert np.array_equal(fa[k], fb[k]), (path, k)      # bit for bit: the runs are deterministic
    for k in sa:
        assert np.array_equal(sa[k], sb[k], equal_nan=True), (path, k)


def peek(path):
    """(has a result, time of the newest checkpoint) of a run file being written, or None before it exists."""
    if not os.path.exists(path):
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with open_run(path) as f:
                _, info = latest_checkpoint(f)
                return "result" in f.attrs, (info or {}).get("time", 0.0)
    except (OSError, KeyError, ValueError):
        return None


def wait_mid_run(path, proc, timeout=600):
    """Wait until ``path`` holds a checkpoint after t = 0 and no result (the run is under way)."""
    t0 = time.time()
    while time.time() - t0 < timeout:
        assert proc.poll() is None, "the sweep ended before its case was under way"
        st = peek(path)
        if st is not None and not st[0] and st[1] > 0:
            return st[1]
        time.sleep(0.05)
    raise AssertionError(f"{path} never got under way")


@pytest.fixture(scope="module")
def serial_ref(tmp_path_factory):
    """A serial sweep of the small bed into one folder; seeds asked for again are not rerun."""
    out = tmp_path_factory.mktemp("ref")

    def run(seeds):
        r = cli("sweep", *BED, "--seeds", seeds, "--serial", "--out", str(out))
        assert r.returncode == 0, r.stderr
        return out
    return run


def test_cases_are_the_cross_product_named_for_their_values(tmp_path):
    scene = get("bed")
    cases = plan(scene, ["quick", "peers"], [0, 3], {"friction": ["0.3", "0.5"], "restitution": ["0.6", "0.9"]},
                 {"shake_time": "0.05"}, 0.2, str(tmp_path))
    names = [c["name"] for c in cases]
    want = [f"{p}-friction={mu}-restitution={e}-seed{s}" for p in ("quick", "peers") for mu in ("0.3", "0.5")
            for e in ("0.6", "0.9") for s in (0, 3)]
    assert names == want
    c = cases[names.index("peers-friction=0.5-restitution=0.6-seed3")]
    assert c["path"] == str(tmp_path / "peers-friction=0.5-restitution=0.6-seed3.h5")
    assert c["seed"] == 3 and c["params"] == {"shake_time": 0.05, "friction": 0.5, "restitution": 0.6}
    # the preset's own values under the grid's: peers is the full bed, quick the small one
    assert c["config"]["n_z"] == 78 and cases[0]["config"]["n_z"] == 24
    assert c["n_particles"] == 12 * 12 * 78 and cases[0]["n_particles"] == 4 * 4 * 24
    assert parse_seeds("0-2,7") == [0, 1, 2, 7] and parse_seeds("4") == [4]


@pytest.mark.parametrize("args, words", [
    (["--grid", "fricton=0.1,0.2"], "unknown parameter 'fricton' (did you mean friction?)"),
    (["--grid", "friction="], "empty value list"),
    (["--seeds", "5-2"], "the range 5-2 is reversed"),
    (["--preset", "huge"], "scene bed has no preset 'huge'"),
    (["--grid", "friction=0.1,-1"], "friction='-1' is out of range"),
    (["--grid", "friction=0.1", "--set", "friction=0.2"], "given in both --grid and --set"),
])
def test_bad_input_is_one_line_exit_2_before_anything_runs(tmp_path, capsys, args, words):
    out = tmp_path / "sweep"
    code = main(["sweep", "bed", *(["--preset", "quick"] if "--preset" not in args else []), *args,
                 "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("taichi-dem: error: ") and words in err[0], err
    assert not out.exists()       # nothing started: not even the folder


def test_results_rows_are_the_runs_json_and_a_failed_case_is_a_row(tmp_path):
    """Two impacts launched at 1 and 1000 m/s (the second stops on the guard at step 0: 1.4 diameters a
    step): the sweep exits 0; the first row holds exactly the JSON of the same run made alone, the
    second the guard's message. The same command again runs nothing and writes the same table."""
    out = tmp_path / "imp"
    args = ["sweep", "impact", "--grid", "speed=1,1000", "--set", "steps_per_contact=10", "--serial", "--out", str(out)]
    r = cli(*args)
    assert r.returncode == 0, r.stderr
    rows = read_csv(out / "results.csv")
    assert [(x["case"], x["status"]) for x in rows] == [("defaults-speed=1-seed0", "ok"),
                                                        ("defaults-speed=1000-seed0", "failed")]
    assert "runaway kinetic energy at step 0" in rows[1]["message"]
    single = cli("run", "impact", "--set", "speed=1", "--set", "steps_per_contact=10", "--out",
                 str(tmp_path / "alone.h5"), "--json")
    assert single.returncode == 0, single.stderr
    ref = json.loads(single.stdout)
    assert rows[0]["speed"] == "1.0" and rows[0]["steps_per_contact"] == "10"
    compared = 0
    for k, v in ref.items():
        if k in ("output", "arch", "precision", "preset", "scene") + TIMING:
            continue
        got = rows[0][k]
        if isinstance(v, float):
            assert float(got) == v, k          # the exact float, not a rounded one
        elif isinstance(v, list):
            assert json.loads(got) == v, k
        else:
            assert got == str(v), k
        compared += 1
    assert compared >= 10 and abs(float(rows[0]["restitution_measured"]) - 0.6) < 0.05
    again = cli(*args)
    assert again.returncode == 0 and "2 of 2 cases finished before" in again.stderr
    assert read_csv(out / "results.csv") == rows          # wall times too: read back, not rerun


def test_interrupted_sweep_skips_finished_cases_and_resumes_the_rest(tmp_path, serial_ref):
    """The serial sweep killed (SIGKILL) while its second case is under way, then started again: the
    first case is not rerun, the second resumes from its checkpoint, and the table and every frame are
    those of an uninterrupted sweep, bit for bit (wall times aside)."""
    ref = serial_ref("0-1")
    out = tmp_path / "sweep"
    args = ["sweep", *BED, "--seeds", "0-1", "--serial", "--out", str(out)]
    p = cli(*args, wait=False, stderr=subprocess.DEVNULL)
    t_kill = wait_mid_run(str(out / "quick-seed1.h5"), p)
    p.send_signal(signal.SIGKILL)
    p.wait()
    with h5py.File(out / "quick-seed0.h5", "r") as f:
        first = json.loads(f.attrs["result"])
    r = cli(*args)
    assert r.returncode == 0, r.stderr
    assert "1 of 2 cases finished before" in r.stderr
    with h5py.File(out / "quick-seed0.h5", "r") as f:
        assert json.loads(f.attrs["result"])["wall_time"] == first["wall_time"]      # not rerun
    with h5py.File(out / "quick-seed1.h5", "r") as f:
        assert json.loads(f.attrs["result"])["resumed_from"] >= t_kill > 0            # resumed, not restarted
    assert without_timing(read_csv(out / "results.csv")) == without_timing(read_csv(ref / "results.csv"))
    for name in ("quick-seed0.h5", "quick-seed1.h5"):
        assert_same_runs(out / name, ref / name)
    # the summary is the ensemble of the two seeds' rows: mean and sample std of two values
    rows = read_csv(out / "results.csv")
    a, b = (float(x["kinetic_energy"]) for x in rows)
    s = {x["observable"]: x for x in read_csv(out / "summary.csv")}["kinetic_energy"]
    assert s["n"] == "2" and s["seeds"] == "0 1" and a != b
    assert float(s["mean"]) == pytest.approx((a + b) / 2, rel=1e-12)
    assert float(s["std"]) == pytest.approx(abs(a - b) / np.sqrt(2), rel=1e-9)
    assert float(s["sem"]) == pytest.approx(abs(a - b) / 2, rel=1e-9)


@pytest.mark.slow
def test_a_worker_killed_mid_run_loses_nothing(tmp_path, serial_ref):
    """Four cases on a LocalCluster of two worker processes; the worker writing one case is killed with
    SIGKILL mid-run: Dask reruns the case on the replacement worker, which resumes it from its checkpoint,
    and every run file's frames are those of a serial sweep, bit for bit."""
    import psutil

    ref = serial_ref("0-3")
    out = tmp_path / "dask"
    log = open(tmp_path / "stderr.txt", "w")
    p = cli("sweep", *BED, "--seeds", "0-3", "--workers", "2", "--out", str(out), wait=False, stderr=log)
    victim = str(out / "quick-seed1.h5")
    t_kill = wait_mid_run(victim, p)
    holders = [c for c in psutil.Process(p.pid).children(recursive=True)
               if any(f.path == victim for f in c.open_files())]
    assert len(holders) == 1
    holders[0].send_signal(signal.SIGKILL)
    p.wait(timeout=900)
    log.close()
    err = open(tmp_path / "stderr.txt").read()
    assert p.returncode == 0, err
    rows = read_csv(out / "results.csv")
    assert [x["status"] for x in rows] == ["ok"] * 4, err
    with h5py.File(victim, "r") as f:
        assert json.loads(f.attrs["result"])["resumed_from"] >= t_kill > 0
    assert without_timing(rows) == without_timing(read_csv(ref / "results.csv"))
    for s in range(4):
        assert_same_runs(out / f"quick-seed{s}.h5", ref / f"quick-seed{s}.h5")
