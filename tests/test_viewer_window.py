"""``taichi-dem view`` in a real window: an X server without a screen (Xvfb) and Mesa's software Vulkan
(lavapipe). Keys are pressed through the X server (xdotool, XTEST), as a user's keyboard would.

Skipped, with the reason, where Xvfb, xdotool or a Vulkan driver is missing (Debian: xvfb, xdotool,
mesa-vulkan-drivers, libvulkan1; .ci/run installs them where it can).
"""
import glob
import json
import os
import shutil
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest

from taichi_dem.engine import Particles
from taichi_dem.io import RunWriter

MISSING = [what for what, ok in (("Xvfb", shutil.which("Xvfb")), ("xdotool", shutil.which("xdotool")),
                                 ("a Vulkan driver (mesa-vulkan-drivers)",
                                  glob.glob("/usr/share/vulkan/icd.d/*.json")))
           if not ok]
pytestmark = pytest.mark.skipif(bool(MISSING), reason=f"needs {', '.join(MISSING)}")

W, H = 480, 360
R = 0.004
BOX = [0.0, 0.08, 0.0, 0.04, 0.0, 0.04]    # the container outline (m)


@pytest.fixture(scope="module")
def display():
    for num in range(91, 99):
        if not os.path.exists(f"/tmp/.X11-unix/X{num}") and not os.path.exists(f"/tmp/.X{num}-lock"):
            break
    proc = subprocess.Popen(["Xvfb", f":{num}", "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    for _ in range(100):
        if os.path.exists(f"/tmp/.X11-unix/X{num}"):
            break
        time.sleep(0.05)
    yield f":{num}"
    proc.terminate()
    proc.wait(10)


def _positions():
    """Frame 0: a row of five spheres along x; frame 1: the same row 24 mm higher."""
    x = np.stack([np.linspace(0.012, 0.068, 5), np.full(5, 0.02), np.full(5, R)], axis=1)
    return x, x + [0.0, 0.0, 0.024]


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("view") / "row.h5")
    x0, x1 = _positions()
    p = Particles(position=x0, radius=R, half_shaft=0.0, density=1000.0, species=[0, 1, 0, 1, 0])
    w = RunWriter(path, scene="row", preset=None, config={}, particles=p, meta=dict(container=dict(box=BOX)))
    for t, x in ((0.0, x0), (0.1, x1)):
        w.write_frame(dict(time=t, position=x, orientation=np.tile([1.0, 0, 0, 0], (5, 1)), velocity=np.zeros((5, 3)),
                           angular_velocity=np.zeros((5, 3)), alive=np.ones(5, bool), container_offset=np.zeros(3)))
    w.close()
    return path


def _xdo(display, *args):
    return subprocess.run(["xdotool", *args], env=dict(os.environ, DISPLAY=display), capture_output=True,
                          text=True, timeout=30)


def _press(display, win, key):
    _xdo(display, "windowfocus", "--sync", win)
    _xdo(display, "key", key)


def _wait(pred, timeout=60.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if pred():
            return True
        time.sleep(0.2)
    return False


def _project(shot_json, points):
    """Pixel (u, v) of world points with the camera matrices the viewer saved beside its screenshot."""
    m = json.load(open(shot_json))
    V, P = np.array(m["view"]), np.array(m["projection"])
    hom = np.c_[points, np.ones(len(points))]
    # GGUI's matrices act on row vectors (glm's layout); normalised y points up, image rows down
    clip = hom @ V @ P
    ndc = clip[:, :3] / clip[:, 3:4]
    return np.c_[(ndc[:, 0] + 1) * 0.5 * m["width"], (1 - ndc[:, 1]) * 0.5 * m["height"]]


def _ink(img, uv, half=1):
    """Whether the pixels around (u, v) differ from the white background."""
    u, v = int(round(uv[0])), int(round(uv[1]))
    patch = img[max(0, v - half):v + half + 1, max(0, u - half):u + half + 1].astype(int)
    return bool(patch.size) and int((255 - patch).sum(axis=2).max()) > 60


def _start(display, args, cwd):
    env = dict(os.environ, DISPLAY=display, TAICHI_DEM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-m", "taichi_dem", "view", *args, "--width", str(W), "--height",
                             str(H), "--paused", "--shots", str(cwd)], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    found = {}

    def window():
        r = _xdo(display, "search", "--name", "taichi-dem view")
        found["id"] = r.stdout.split()[0] if r.returncode == 0 and r.stdout.split() else None
        return found["id"] is not None or proc.poll() is not None
    assert _wait(window, 120) and proc.poll() is None, proc.communicate()[1][-2000:]
    time.sleep(1.0)
    return proc, found["id"]


def test_view_window_draws_the_run_and_answers_keys(display, run_file, tmp_path):
    proc, win = _start(display, [run_file], tmp_path)
    try:
        _press(display, win, "p")                          # screenshot of frame 0
        assert _wait(lambda: os.path.exists(tmp_path / "view-row-000.png.json")), "no screenshot after p"
        _press(display, win, "n")                          # one frame on (paused)
        _press(display, win, "p")
        assert _wait(lambda: os.path.exists(tmp_path / "view-row-001.png.json")), "no screenshot after n, p"
        _press(display, win, "Escape")
        assert proc.wait(30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    x0, x1 = _positions()
    for k, (here, gone) in enumerate(((x0, x1), (x1, x0))):
        png = str(tmp_path / f"view-row-{k:03d}.png")
        img = cv2.imread(png)
        assert img.shape == (H, W, 3)
        uv, uv_gone = _project(png + ".json", here), _project(png + ".json", gone)
        assert all(0 <= u < W and 0 <= v < H for u, v in uv)
        # every sphere of this frame is drawn where the camera projects it ...
        assert all(_ink(img, p) for p in uv), f"frame {k}: a sphere missing"
        # ... and the places of the other frame's spheres (24 mm = 3 radii away) are empty, save walls
        assert sum(_ink(img, p, half=0) for p in uv_gone) <= 1, f"frame {k}: spheres where the other frame has them"
        # the container's floor edges are drawn (lines, grey)
        corners = np.array([[BOX[0], BOX[2], 0.0], [BOX[1], BOX[2], 0.0]])
        a, b = _project(png + ".json", corners)
        along = [a + s * (b - a) for s in np.linspace(0.1, 0.9, 9)]
        assert sum(_ink(img, p) for p in along) >= 7, f"frame {k}: no wall line"


def test_view_live_steps_and_writes_a_frame(display, tmp_path):
    out = tmp_path / "live.h5"
    proc, win = _start(display, ["--live", "impact", "--preset", "quick", "--every", "0.00002", "--out", str(out)],
                       tmp_path)
    try:
        for key in ("n", "n", "w"):
            _press(display, win, key)
        assert _wait(lambda: out.exists()), "no run file after w"
        _press(display, win, "Escape")
        assert proc.wait(60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    import taichi_dem as td

    run = td.open_run(str(out))
    assert run.scene == "impact" and len(run) == 1
    # two single steps of 2e-5 s (the impact scene's dt is 2e-6 s: ten steps each)
    assert run.times[0] == pytest.approx(4e-5, abs=1e-9)
