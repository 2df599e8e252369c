"""Rod axes, angles with the horizontal and the Vertical Ordering Ratio (thesis ch. 3)."""
import math

import numpy as np
import pytest

from taichi_dem.analysis import rods


def _quat_about(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def _rodrigues(axis, angle):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def test_axis_from_quaternion_matches_rotation_matrix():
    rng = np.random.default_rng(3)
    for _ in range(20):
        ax, ang = rng.normal(size=3), rng.uniform(-math.pi, math.pi)
        q = _quat_about(ax, ang)
        expected = _rodrigues(ax, ang) @ np.array([0.0, 0.0, 1.0])
        np.testing.assert_allclose(rods.rod_axis_from_quaternion(q), expected, atol=1e-12)
        # a non-normalised quaternion describes the same rotation
        np.testing.assert_allclose(rods.rod_axis_from_quaternion(3.7 * q), expected, atol=1e-12)
    np.testing.assert_allclose(rods.rod_axis_from_quaternion([1, 0, 0, 0]), [0, 0, 1])


def test_lattice_of_rods_at_known_angles():
    # rods tilted from the vertical about x by alpha: angle with the horizontal = 90 - alpha
    alphas = np.radians([0.0, 30.0, 60.0, 90.0, 120.0, 180.0])
    q = np.array([_quat_about([1, 0, 0], a) for a in alphas])
    ang = rods.angle_with_horizontal(rods.rod_axis_from_quaternion(q))
    np.testing.assert_allclose(ang, [90, 60, 30, 0, 30, 90], atol=1e-10)
    # half the rods at 10 deg, half at 50 deg (in the x-z plane): mean 30 deg
    th = np.radians(np.r_[np.full(8, 10.0), np.full(8, 50.0)])
    axes = np.stack([np.cos(th), np.zeros_like(th), np.sin(th)], axis=1)
    assert rods.mean_angle_with_horizontal(axes) == pytest.approx(30.0, abs=1e-10)
    # frames axis
    assert rods.mean_angle_with_horizontal(np.stack([axes, -axes])).tolist() == pytest.approx([30, 30])


def test_random_orientations_give_the_known_means():
    rng = np.random.default_rng(4)
    v = rng.normal(size=(200_000, 3))               # isotropic in 3-D: mean = pi/2 - 1 rad
    assert rods.mean_angle_with_horizontal(v) == pytest.approx(math.degrees(math.pi / 2 - 1), abs=0.2)
    phi = rng.uniform(0, 2 * math.pi, 200_000)      # uniform in a vertical plane: 45 deg
    v2 = np.stack([np.cos(phi), np.zeros_like(phi), np.sin(phi)], axis=1)
    assert rods.mean_angle_with_horizontal(v2) == pytest.approx(45.0, abs=0.2)


def test_bottom_two_of_eight_layers():
    rng = np.random.default_rng(5)
    n = 256
    z = np.repeat(np.arange(8), 32) * 0.01 + rng.uniform(0, 0.005, n)   # 8 layers of 32 rods
    th = np.where(np.arange(n) < 64, np.radians(80.0), np.radians(10.0))
    axes = np.stack([np.cos(th), np.zeros(n), np.sin(th)], axis=1)
    perm = rng.permutation(n)
    assert rods.bottom_layers_mean_angle(z[perm], axes[perm]) == pytest.approx(80.0, abs=1e-9)
    # the bottom three layers: (64 * 80 + 32 * 10) / 96
    assert rods.bottom_layers_mean_angle(z, axes, n_bottom=3) == pytest.approx((64 * 80 + 320) / 96)
    assert rods.bottom_layers_mean_angle(z, axes, n_rods=32) == pytest.approx(80.0)


def test_geometric_bound_and_vor():
    # D = 1, L = 3 (shaft 2) in a layer of height 2: sin(theta) = (2 - 1) / 2
    assert rods.max_angle_in_layer(1.0, 3.0, 2.0) == pytest.approx(30.0, abs=1e-12)
    assert rods.max_angle_in_layer(1.0, 3.0, 3.5) == pytest.approx(90.0)
    assert rods.max_angle_in_layer(1.0, 3.0, 0.9) == pytest.approx(0.0)
    np.testing.assert_allclose(rods.max_angle_in_layer(0.0081, np.array([0.023, 0.0129]), 0.0162),
                               np.degrees(np.arcsin([0.0081 / 0.0149, 1.0])), atol=1e-9)
    assert rods.vertical_ordering_ratio(60.0) == pytest.approx(2 / 3)
    assert rods.vertical_ordering_ratio(15.0, rods.max_angle_in_layer(1.0, 3.0, 2.0)) == pytest.approx(0.5)
    with pytest.raises(ValueError):
        rods.vertical_ordering_ratio(10.0, 0.0)
