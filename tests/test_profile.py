"""Surface profile of a bed from side-view images (analysis.profile) on synthetic images with a
known surface: coloured disc particles / textured layers, lighting gradient, Gaussian blur,
noise and JPEG re-encoding at quality 70 (analysis.synthetic)."""
import json
import math

import numpy as np
import pytest

from taichi_dem.analysis import profile as P
from taichi_dem.analysis import synthetic as S
from taichi_dem.analysis.imagemeta import write_png
from taichi_dem.app.commands import cli_profile

W = 480


def _rms_px(res, truth):
    err = np.asarray(res["v_edge"]) - truth["v_edge"]
    assert np.isfinite(err).all()
    return float(np.sqrt(np.mean(err ** 2)))


@pytest.mark.parametrize("kind,particles,seed", [
    ("linear", "discs", 0), ("linear", "bands", 1), ("piecewise", "discs", 2),
    ("piecewise", "bands", 3), ("sine", "discs", 4), ("sine", "bands", 5)])
def test_profile_degraded_within_1px_and_half_degree(kind, particles, seed):
    # gradient 25 %, blur sigma 1.2 px, noise sigma 6, JPEG q=70 (the synthetic defaults)
    img, truth = S.profile_scene(width=W, kind=kind, particles=particles, seed=seed, jpeg_quality=70)
    meta = dict(truth["meta"])
    meta.pop("background_bgr")  # photograph: background estimated from the image
    res = P.analyze_profile(img, meta)
    assert _rms_px(res, truth) <= 1.0  # px RMS (measured 0.3-0.7)
    xr = (0.3 * W * 1e-4, 0.7 * W * 1e-4) if kind == "piecewise" else None
    angle = P.mean_slope_angle(res["x"], res["z"], xr)
    true_angle = P.mean_slope_angle(truth["x"], truth["z"], xr)
    assert abs(angle - true_angle) <= 0.5  # degrees (measured <= 0.2)
    if kind != "sine":
        assert abs(true_angle - 20.0) < 0.05


def test_strong_gradient_and_given_background():
    img, truth = S.profile_scene(gradient=0.4, noise_sigma=10, blur_sigma=2.0, seed=7)
    res = P.analyze_profile(img, truth["meta"], background=truth["meta"]["background_bgr"])
    assert _rms_px(res, truth) <= 1.0
    assert abs(res["angle_deg"] - 20.0) <= 0.5


def test_clean_render_world_units():
    img, truth = S.profile_scene(gradient=0, blur_sigma=0, noise_sigma=0, jpeg_quality=None, seed=8)
    res = P.analyze_profile(img, truth["meta"])
    assert _rms_px(res, truth) <= 1.0
    s = truth["meta"]["metres_per_pixel"]
    np.testing.assert_allclose(res["x"], (np.arange(W) + 0.5) * s)
    assert np.sqrt(np.mean((res["z"] - truth["z"]) ** 2)) <= 1.0 * s
    assert abs(res["angle_deg"] - 20.0) <= 0.5


def test_segment_material_fills_gaps_and_drops_flying_particles():
    img, truth = S.profile_scene(kind="linear", seed=9, noise_sigma=0, jpeg_quality=None)
    import cv2
    cv2.circle(img, (60, 20), 4, (40, 40, 200), -1)  # a particle in flight above the bed
    mask = P.segment_material(img)
    v = np.arange(img.shape[0])[:, None] + 0.5
    below = v > truth["v_edge"][None, :] + 3
    above = v < truth["v_edge"][None, :] - 3
    assert mask[below].all()  # no holes inside the bed
    assert not mask[above].any()  # no flying particle, no background


def test_local_slope_and_mean_angle_on_lines():
    x = np.linspace(0, 0.1, 201)
    z = 0.02 + math.tan(math.radians(30)) * x
    z[50] = np.nan
    sl = P.local_slope(x, z, 0.01)
    assert np.nanmax(np.abs(sl - math.tan(math.radians(30)))) < 1e-9
    assert np.isnan(sl[50])
    assert abs(P.mean_slope_angle(x, z) - 30.0) < 1e-9
    assert abs(P.mean_slope_angle(x, -z, (0.02, 0.08)) + 30.0) < 1e-9
    with pytest.raises(ValueError):
        P.mean_slope_angle(x, z, (1.0, 2.0))


def test_profile_image_scale_from_metadata_or_argument(tmp_path):
    img, truth = S.profile_scene(seed=10)
    with_meta = str(tmp_path / "bed.png")
    write_png(with_meta, img, truth["meta"])
    res = P.profile_image(with_meta)
    assert res["scale_source"] == "metadata" and res["metres_per_pixel"] == truth["meta"]["metres_per_pixel"]
    assert abs(res["angle_deg"] - 20.0) <= 0.5
    bare = str(tmp_path / "photo.png")
    write_png(bare, img, None)
    with pytest.raises(ValueError, match="--scale"):
        P.profile_image(bare)
    res2 = P.profile_image(bare, scale=2e-4, x_range=(0.01, 0.08))
    assert res2["metres_per_pixel"] == 2e-4 and abs(res2["angle_deg"] - 20.0) <= 0.5


def test_outputs_csv_overlay_and_plot(tmp_path):
    img, truth = S.profile_scene(seed=11)
    res = P.analyze_profile(img, truth["meta"])
    csv_p, png_p = tmp_path / "p.csv", tmp_path / "o.png"
    P.write_profile_outputs(res, str(csv_p), str(png_p), img)
    lines = csv_p.read_text().splitlines()
    assert lines[0] == "x_m,z_m,slope" and len(lines) == W + 1
    row = [float(t) for t in lines[100].split(",")]
    assert abs(row[2] - math.tan(math.radians(20))) < 0.05
    import cv2
    ov = cv2.imread(str(png_p))
    assert ov.shape == img.shape and (ov != img).any()
    pytest.importorskip("matplotlib")
    plot = tmp_path / "series.png"
    P.overlay_profiles([("t0", res["x"], res["z"]), ("t1", truth["x"], truth["z"] - 0.002)], str(plot))
    assert plot.stat().st_size > 1000


def test_cli_profile_json_and_errors(tmp_path, capsys):
    img, truth = S.profile_scene(seed=12)
    path = str(tmp_path / "bed.png")
    write_png(path, img, truth["meta"])
    csv_p, ov_p = str(tmp_path / "p.csv"), str(tmp_path / "ov.png")
    assert cli_profile([path, "--json", "--csv", csv_p, "--overlay", ov_p]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    data = json.loads(out[-1])
    assert {"x", "z", "angle_deg"} <= set(data)
    assert len(data["x"]) == len(data["z"]) == W
    assert abs(data["angle_deg"] - 20.0) <= 0.5
    assert (tmp_path / "p.csv").exists() and (tmp_path / "ov.png").exists()
    assert cli_profile([path, "--x-range", "0.01", "0.03", "--background", "228,232,235"]) == 0
    assert "mean slope angle" in capsys.readouterr().out
    # bad input: exit code 2 and one line on stderr
    for argv in ([str(tmp_path / "missing.png")], [path, "--background", "red"], [path, "--scale", "-1"]):
        assert cli_profile(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "error" in err[0]
    blank = str(tmp_path / "blank.png")
    write_png(blank, np.full((100, 120, 3), 230, np.uint8), truth["meta"])
    assert cli_profile([blank]) == 2
    assert "no granular material" in capsys.readouterr().err
    bare = str(tmp_path / "photo.png")
    write_png(bare, img, None)
    assert cli_profile([bare, "--json"]) == 2
    assert "--scale" in capsys.readouterr().err
