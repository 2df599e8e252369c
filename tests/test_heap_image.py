"""Angle of repose of a conical heap (analysis.heap, thesis §5.4): from a synthetic side view
(rounded apex, pedestal, rough surface, gradient, blur, noise, JPEG 70) and from the positions of
a packed cone of spheres."""
import math

import numpy as np
import pytest

from taichi_dem.analysis import heap as H
from taichi_dem.analysis import synthetic as S
from taichi_dem.analysis.imagemeta import write_png


@pytest.mark.parametrize("angle,seed,radius_px", [(28.8, 0, 200.0), (20.0, 1, 200.0), (40.0, 2, 150.0)])
def test_heap_image_angle_within_1p5_degree(angle, seed, radius_px):
    img, truth = S.heap_scene(angle_deg=angle, seed=seed, base_radius_px=radius_px)
    res = H.heap_angle_from_image(img, truth["meta"])
    assert abs(res["angle_deg"] - angle) <= 1.5  # measured <= 0.15
    assert abs(res["left_deg"] - angle) <= 1.5 and abs(res["right_deg"] - angle) <= 1.5
    s = truth["meta"]["metres_per_pixel"]
    assert abs(res["apex_x"] - truth["apex_u"] * s) < 5 * s


def test_heap_image_file(tmp_path):
    img, truth = S.heap_scene(seed=3)
    path = str(tmp_path / "heap.png")
    write_png(path, img, truth["meta"])
    res = H.heap_angle_from_image(path)
    assert abs(res["angle_deg"] - 28.8) <= 1.5


def test_flank_angles_on_exact_profile_with_floor():
    x = np.linspace(-0.03, 0.03, 601)
    t = math.tan(math.radians(35))
    z = np.maximum(0.012 - np.abs(x) * t, 0.0)  # heap on a flat floor, sharp apex
    res = H.flank_angles(x, z)
    assert abs(res["angle_deg"] - 35.0) < 0.05
    assert res["base_z"] == [0.0, 0.0]


@pytest.mark.parametrize("angle,seed", [(28.8, 0), (20.0, 1), (40.0, 2)])
def test_heap_angle_from_positions_within_1p5_degree(angle, seed):
    pos, rad = S.packed_cone(angle_deg=angle, seed=seed)
    res = H.heap_angle_from_positions(pos, rad, center=(0.0, 0.0))
    assert abs(res["angle_deg"] - angle) <= 1.5  # measured <= 0.7
    # same heap shifted and with y vertical
    shifted = pos[:, [0, 2, 1]] + np.array([0.1, 0.5, -0.2])
    res2 = H.heap_angle_from_positions(shifted, rad, center=(0.1, -0.2), axis=1)
    assert abs(res2["angle_deg"] - res["angle_deg"]) < 1e-6
