"""Completely inelastic bouncing ball (thesis §3.5, Fig 3.9): analytic facts of the map."""
import json
import math

import numpy as np
import pytest

from taichi_dem.analysis import ibbm

TWO_PI = 2 * math.pi


def test_brent_root_on_known_constants():
    # Dottie number: the root of cos x = x
    assert ibbm.brent_root(lambda x: math.cos(x) - x, 0.0, 1.0) == pytest.approx(0.7390851332151607, abs=1e-12)
    assert ibbm.brent_root(lambda x: x ** 3 - 2.0, 0.0, 3.0) == pytest.approx(2 ** (1 / 3), abs=1e-12)
    with pytest.raises(ValueError):
        ibbm.brent_root(lambda x: x * x + 1.0, -1.0, 1.0)


def test_takeoff_where_plate_acceleration_is_minus_g():
    for g in (1.2, 2.0, 3.0, 5.0):
        phi = ibbm.takeoff_phase(g)
        assert phi == pytest.approx(math.asin(1 / g), abs=1e-15)
        # plate acceleration in units of g: -Gamma sin(phi) = -1 at take-off
        assert -g * math.sin(phi) == pytest.approx(-1.0, abs=1e-12)


@pytest.mark.parametrize("g", [0.3, 0.99, 1.0])
def test_no_takeoff_below_gamma_one(g):
    s = ibbm.ibbm_summary(g)
    assert s["takeoff_phase_rad"] is None
    assert s["flight_fraction"] == 0.0
    assert s["period_multiplier"] == 1
    assert ibbm.simulate(g, 5)["flight"].size == 0


def test_first_flight_against_brute_force_gap_scan():
    g = 2.0
    sim = ibbm.simulate(g, 1)
    th, psi = sim["takeoff"][0], sim["landing"][0]
    # G ~ cos(th) s^3 / 6 near take-off is below round-off for s < 1e-3: start the scan there
    s = np.linspace(1e-3, 4 * math.pi, 2_000_001)
    gp = ibbm.gap(s, th, g)
    first = s[np.argmax(gp <= 0)]                   # first sampled non-positive gap
    assert psi - th == pytest.approx(first, abs=1e-5)
    assert np.all(gp[s < psi - th - 1e-6] > 0)      # ball above the plate during the flight
    # landing: ball (plate velocity at take-off minus g t) slower than the plate
    v_ball = math.cos(th) - (psi - th) / g
    assert v_ball < math.cos(psi)


def test_period_one_below_resonance():
    s = ibbm.ibbm_summary(3.0, n_transient=50, n_record=64)
    assert s["period_multiplier"] == 1 and s["flights_per_repeat"] == 1
    assert 0.5 < s["flight_fraction"] < 1.0
    assert ibbm.simulate(3.0, 3)["stuck"].all()     # rides the plate after every landing


def test_flight_locked_to_one_period_between_thresholds():
    # Flight of exactly one period exists for Gamma >= sqrt(1 + pi^2) = 3.297 (cos th* = pi/Gamma)
    assert ibbm.locking_threshold(1) == pytest.approx(3.2969, abs=1e-4)
    for g in (3.4, 3.6):
        s = ibbm.ibbm_summary(g)
        assert s["period_multiplier"] == 1
        assert s["flight_fraction"] == pytest.approx(1.0, abs=1e-9)
        assert s["cycle_takeoff_phases_rad"][0] == pytest.approx(math.acos(math.pi / g), abs=1e-7)


def test_period_doubling_at_sqrt_4_plus_pi2():
    gpd = ibbm.period_doubling_threshold(1)
    assert gpd == pytest.approx(3.7242, abs=1e-4)
    assert ibbm.ibbm_summary(gpd - 0.01)["period_multiplier"] == 1
    s = ibbm.ibbm_summary(gpd + 0.01)
    assert s["period_multiplier"] == 2 and s["flights_per_repeat"] == 2
    long_, short = sorted(s["cycle_flights_periods"], reverse=True)
    assert long_ > 1.0 > short
    assert long_ + short == pytest.approx(2.0, abs=1e-9)   # no sticking: 2 flights in 2 periods


def test_thesis_4g_and_6g_cases():
    # §3.5: at 4 g alternate short and long flights, total periodicity twice the excitation period
    s4 = ibbm.ibbm_summary(4.0)
    assert s4["period_multiplier"] == 2 and s4["flights_per_repeat"] == 2
    a, b = s4["cycle_flights_periods"]
    assert abs(a - b) > 0.1
    # at 6 g the flights are all the same but the period is still twice the excitation period
    s6 = ibbm.ibbm_summary(6.0)
    assert s6["period_multiplier"] == 2 and s6["flights_per_repeat"] == 1
    assert 1.0 < s6["flight_fraction"] < 2.0


def test_second_resonance_and_its_doubling():
    assert ibbm.locking_threshold(2) == pytest.approx(math.sqrt(1 + 4 * math.pi ** 2))
    g = 6.45                                        # between 6.362 and 6.594
    s = ibbm.ibbm_summary(g)
    assert s["period_multiplier"] == 2 and s["flights_per_repeat"] == 1
    assert s["flight_fraction"] == pytest.approx(2.0, abs=1e-9)
    assert s["cycle_takeoff_phases_rad"][0] == pytest.approx(math.acos(2 * math.pi / g), abs=1e-7)
    assert ibbm.ibbm_summary(ibbm.period_doubling_threshold(2) + 0.03)["period_multiplier"] == 4


def test_flight_times_units():
    f = 12.5
    per = ibbm.flight_times(2.5, 4)
    sec = ibbm.flight_times(2.5, 4, frequency=f)
    np.testing.assert_allclose(sec, per / f, rtol=1e-12)
    np.testing.assert_allclose(per, per[0], rtol=1e-12)    # period 1 from the first flight


def test_detect_period_on_synthetic_sequences():
    base = np.array([0.3, 1.1, 2.0])                         # 3 flights covering 5 periods
    seq = np.concatenate([base + TWO_PI * 5 * j for j in range(20)])
    assert ibbm.detect_period(seq) == (3, 5)
    quasi = TWO_PI * np.cumsum(np.full(200, (1 + math.sqrt(5)) / 2))   # golden-ratio rotation
    quasi += 0.1 * np.sin(np.arange(200) * 0.7)
    assert ibbm.detect_period(quasi) == (None, None)


def test_summary_is_json_ready():
    s = ibbm.ibbm_summary(2.0)
    for key in ("takeoff_phase_rad", "flight_fraction", "period_multiplier"):
        assert key in s
    json.dumps(s)
