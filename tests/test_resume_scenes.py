"""A rods_periodic run stopped inside the window where eq 3.6's peak is sampled, then resumed, ends with
the observables of the same run left alone: the dense samples are series samples of the generic loop
(scheduled by the scene), so the resumed run finds those taken before the stop in its file."""
import json
import signal
import subprocess
import sys

import h5py
import numpy as np

from taichi_dem import scenes

from test_crash_safety import _env, start


def frame_time(path) -> float:
    from taichi_dem.io.runfile import open_run
    try:
        with open_run(str(path)) as f:
            t = f["frames/time"]
            return float(t[-1]) if t.shape[0] else -1.0
    except (OSError, KeyError):
        return -1.0


def test_rods_periodic_resumed_inside_the_energy_window_gives_the_uninterrupted_result(tmp_path):
    import time

    v = scenes.get("rods_periodic").resolve("quick")
    end = v["settle_time"] + v["shake_time"]
    window = end - v["energy_cycles"] / v["frequency"]
    run = ["run", "rods_periodic", "--preset", "quick", "--frames-every", "0.01", "--checkpoint-every", "0.02",
           "--threads", "1", "--quiet", "--json"]
    whole = subprocess.run([sys.executable, "-m", "taichi_dem", *run, "--out", str(tmp_path / "a.h5")], env=_env(),
                           capture_output=True, text=True, timeout=600)
    assert whole.returncode == 0, whole.stderr
    a = json.loads(whole.stdout)
    out = tmp_path / "b.h5"
    p = start(out, *run)
    t0 = time.monotonic()
    while frame_time(out) < window + 0.5 * (end - window):        # stopped half-way through the window
        assert p.poll() is None, p.communicate()
        assert time.monotonic() - t0 < 600
        time.sleep(0.05)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 143, err
    with h5py.File(out, "r") as f:
        t_stop = float(f["frames/time"][-1])
        assert window < t_stop < end - 0.01
    r = subprocess.run([sys.executable, "-m", "taichi_dem", "run", "--resume", str(out), "--quiet", "--json"],
                       env=_env(), capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    b = json.loads(r.stdout)
    assert b["resumed_from"] == t_stop
    for k in ("peak_fluctuant_energy", "ek_over_ur", "regime", "vor", "mean_angle", "bottom_layers_mean_angle"):
        assert b[k] == a[k], k                                      # bit for bit
    with h5py.File(tmp_path / "a.h5", "r") as fa, h5py.File(out, "r") as fb:
        np.testing.assert_array_equal(fa["series/time"][()], fb["series/time"][()])
        np.testing.assert_array_equal(fa["series/fluctuant_energy"][()], fb["series/fluctuant_energy"][()])
