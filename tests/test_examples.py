"""The scripts under examples/ run as a user runs them, and say something true about the physics."""
import json
import os
import subprocess
import sys

import cv2
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
R = 0.002   # m, the example's bead radius


def test_column_collapse_example(tmp_path):
    env = dict(os.environ, TAICHI_DEM_THREADS=os.environ.get("TAICHI_DEM_THREADS", "1"))
    out = subprocess.run([sys.executable, os.path.join(ROOT, "examples", "column_collapse.py"), "--out",
                          str(tmp_path)], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["n_particles"] == 168 and abs(res["sim_time"] - 0.5) < 1e-9
    # a column 14 beads (57 mm) high collapsed: lower, at rest, its surface falling to the right
    assert res["max_height"] < 0.6 * 14 * 2.05 * R
    assert res["kinetic_energy"] < 1e-6
    assert -35.0 < res["angle_deg"] < -3.0
    # the image's profile and the particles' positions agree on the heap's top (half a bead)
    assert abs(res["profile_max_height"] - res["max_height"]) < R
    for name in ("energy.png", "side.png", "profile.png"):
        img = cv2.imread(str(tmp_path / name))
        assert img is not None and img.std() > 5      # a picture, not a blank
    side = cv2.imread(str(tmp_path / "side.png"))
    assert np.mean(np.any(side < 200, axis=2)) > 0.1   # the beads cover a tenth of the view
