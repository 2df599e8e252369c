"""Mean rod angle with the horizontal from images (analysis.rod_angle, thesis Fig 3.4) on synthetic
spherocylinder silhouettes at known orientations, some crossing / side by side / end to end."""
import json
import math

import numpy as np
import pytest

from taichi_dem.analysis import rod_angle as R
from taichi_dem.analysis import synthetic as S
from taichi_dem.analysis.imagemeta import write_png
from taichi_dem.app.commands import cli_rod_angle


@pytest.mark.parametrize("seed", [0, 3])
def test_mean_angle_within_3_degrees_with_touching_rods(seed):
    img, truth = S.rod_scene(seed=seed)  # 54 single rods + 8 touching pairs, gradient, blur, noise, JPEG 70
    assert len(truth["angles_deg"]) >= 50 and (truth["group"] > 0).sum() >= 10
    res = R.rod_angles_from_image(img, meta=truth["meta"])
    assert abs(res["mean_angle_deg"] - truth["angles_deg"].mean()) <= 3.0  # measured <= 1.2
    assert res["count"] >= 54 and res["count"] + 2 * res["n_flagged"] <= len(truth["angles_deg"]) + 2
    assert res["n_split"] >= 4  # some touching groups were split into rods
    assert all(0.0 <= a <= 90.0 for a in res["angles_deg"])
    assert abs(res["rod_diameter_px"] - truth["diameter_px"]) < 2.0


def test_light_rods_on_dark_background_and_mask_input():
    img, truth = S.rod_scene(seed=5, rod_bgr=(60, 200, 230), background_bgr=(40, 30, 30), n_crossing=1,
                             n_side=1, n_end=1)
    res = R.rod_angles_from_image(img)  # background estimated from the borders
    assert abs(res["mean_angle_deg"] - truth["angles_deg"].mean()) <= 3.0
    clean, truth2 = S.rod_scene(seed=6, gradient=0, blur_sigma=0, noise_sigma=0, jpeg_quality=None,
                                n_crossing=0, n_side=0, n_end=0, n_single=50)
    mask = clean.mean(axis=2) < 128
    res2 = R.rod_angles_from_image(mask)
    assert res2["count"] == 50 and res2["n_flagged"] == 0
    err = np.sort(res2["angles_deg"]) - np.sort(truth2["angles_deg"])
    assert np.abs(err).max() < 2.0


@pytest.mark.parametrize("deg", [0.0, 17.0, 45.0, 72.0, 90.0, 135.0])
def test_blob_orientation_single_rod(deg):
    import cv2
    img = np.zeros((120, 120), np.uint8)
    t = math.radians(deg)
    c, s = math.cos(t) * 25, -math.sin(t) * 25  # y down
    cv2.line(img, (int(round((60 - c) * 16)), int(round((60 - s) * 16))),
             (int(round((60 + c) * 16)), int(round((60 + s) * 16))), 1, 16, cv2.LINE_8, shift=4)
    o = R.blob_orientation(img)
    assert abs((o["orientation_deg"] - deg + 90) % 180 - 90) < 1.0
    assert abs(o["angle_deg"] - min(deg % 180, 180 - deg % 180)) < 1.0


def test_cli_rod_angle(tmp_path, capsys):
    img, truth = S.rod_scene(seed=1)
    path = str(tmp_path / "rods.png")
    write_png(path, img, truth["meta"])
    assert cli_rod_angle([path, "--json"]) == 0
    data = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert {"mean_angle_deg", "count", "n_flagged", "angles_deg"} <= set(data)
    assert abs(data["mean_angle_deg"] - truth["angles_deg"].mean()) <= 3.0
    assert cli_rod_angle([path, "--aspect", str(40 / 14)]) == 0
    assert "mean angle" in capsys.readouterr().out
    assert cli_rod_angle([str(tmp_path / "missing.png"), "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0]
