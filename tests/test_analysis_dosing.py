"""Hand-made dosing records with values worked out by hand (thesis ch. 5, eq 5.1, eq 5.2)."""
import numpy as np
import pytest

from taichi_dem.analysis import coil, discharge
from taichi_dem.analysis import dosing as ds

NAN = np.nan


# ----------------------------------------------------------------- schedule and windows

def test_schedule_thesis_values():
    # cycle = 2.24 + 0.32 = 2.56 s: starts 1, 3.56, 6.12; rotation ends 3.24, 5.80, 8.36
    s, e = ds.dose_schedule(3, ds.DOSE_TIME_S, ds.REST_TIME_S, t_start=1.0)
    np.testing.assert_allclose(s, [1.0, 3.56, 6.12], atol=1e-12)
    np.testing.assert_allclose(e, [3.24, 5.80, 8.36], atol=1e-12)
    s2, ec = ds.cycle_windows(3, 2.24, 0.32, t_start=1.0)
    np.testing.assert_allclose(s2, s)
    np.testing.assert_allclose(ec, [3.56, 6.12, 8.68], atol=1e-12)
    assert ds.TURNS_PER_DOSE == pytest.approx(ds.DOSE_TIME_S * ds.COIL_RPM / 60.0)


def test_dose_index_rest_and_boundaries():
    # cycles (0,2], (2,4], (4,6] (dose 1 s + rest 1 s)
    s, e = ds.cycle_windows(3, 1.0, 1.0)
    t = [0.0, 0.5, 1.5, 2.0, 2.0 + 1e-12, 2.5, 3.99, 4.0, 6.0, 6.5, -1.0, NAN]
    # 0.0 = start of dose 0 (nothing rotated yet) -> -1; 1.5 is in the rest after dose 0 -> 0;
    # 2.0 exactly = start of dose 1 -> still dose 0; 2.0 + 1e-12 within atol 1e-9 -> dose 0;
    # 6.0 = end of the last cycle -> 2; 6.5 after every cycle, -1 before, NaN inside -> -1
    expect = [-1, 0, 0, 0, 0, 1, 1, 1, 2, -1, -1, -1]
    np.testing.assert_array_equal(ds.dose_index(t, s, e), expect)
    # without slack 2 + 1e-12 goes to dose 1, while exactly 2.0 (and 4.0, 6.0) stay with the
    # dose that ends there: cycles are open on the left, closed on the right
    assert ds.dose_index([2.0 + 1e-12], s, e, atol=0.0)[0] == 1
    np.testing.assert_array_equal(ds.dose_index([0.0, 2.0, 4.0, 6.0], s, e, atol=0.0),
                                  [-1, 0, 1, 2])


def test_dose_index_gap_between_cycles():
    # windows (0,1] and (3,4]: 2.0 falls in the gap
    np.testing.assert_array_equal(ds.dose_index([0.5, 2.0, 3.5], [0.0, 3.0], [1.0, 4.0]),
                                  [0, -1, 1])
    with pytest.raises(ValueError):
        ds.dose_index([0.5], [0.0, 0.5], [1.0, 1.5])          # overlapping windows


# ----------------------------------------------------------------- dose masses

def _record():
    """8 beads, cycles (0,2], (2,4], (4,6]."""
    left = np.array([0.5, 1.9, 2.0, 2.1, 3.0, 5.5, NAN, 7.0])
    mass = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0])
    species = np.array([0, 1, 0, 1, 1, 0, 0, 1])
    return left, mass, species


def test_dose_masses_by_hand():
    left, mass, _ = _record()
    s, e = ds.cycle_windows(3, 1.0, 1.0)
    # dose 0: t = 0.5, 1.9, 2.0 -> 1 + 2 + 3 = 6; dose 1: 2.1, 3.0 -> 4 + 5 = 9; dose 2: 5.5 -> 6
    np.testing.assert_allclose(ds.dose_masses(left, mass, s, e), [6.0, 9.0, 6.0])


def test_dose_masses_by_species_by_hand():
    left, mass, sp = _record()
    s, e = ds.cycle_windows(3, 1.0, 1.0)
    by = ds.dose_masses_by_species(left, mass, sp, 2, s, e)
    # dose 0: sp0 = 1 + 3, sp1 = 2; dose 1: sp1 = 4 + 5; dose 2: sp0 = 6
    np.testing.assert_allclose(by, [[4.0, 2.0], [0.0, 9.0], [6.0, 0.0]])
    np.testing.assert_allclose(by.sum(axis=1), ds.dose_masses(left, mass, s, e))
    with pytest.raises(ValueError):
        ds.dose_masses_by_species(left, mass, sp + 1, 2, s, e)


def test_mass_conservation():
    left, mass, _ = _record()
    s, e = ds.cycle_windows(3, 1.0, 1.0)
    b = ds.mass_balance(left, mass, s, e)
    # total 36 = dosed 21 + unassigned 8 (t = 7.0, after the last cycle) + remaining 7 (NaN)
    assert b["total"] == 36.0 and b["dosed"] == 21.0
    assert b["unassigned"] == 8.0 and b["remaining"] == 7.0
    assert b["dosed"] + b["unassigned"] + b["remaining"] == b["total"]
    # random record: the identity holds whatever the times
    rng = np.random.default_rng(3)
    lt = rng.uniform(-1.0, 30.0, 500)
    lt[rng.random(500) < 0.2] = NAN
    m = rng.uniform(1e-6, 5e-6, 500)
    s, e = ds.cycle_windows(10, 2.24, 0.32)
    b = ds.mass_balance(lt, m, s, e)
    assert b["dosed"] + b["unassigned"] + b["remaining"] == pytest.approx(b["total"], rel=1e-12)


# ----------------------------------------------------------------- NPM, eq 5.2

def test_npm_per_dose():
    # doses 2, 3, 5 of a 10 kg fill: inclusive 0.2, 0.5, 1.0; exclusive 0, 0.2, 0.5
    np.testing.assert_allclose(ds.npm([2.0, 3.0, 5.0], 10.0), [0.2, 0.5, 1.0])
    np.testing.assert_allclose(ds.npm([2.0, 3.0, 5.0], 10.0, include_current=False),
                               [0.0, 0.2, 0.5])


def test_npm_at_time_endpoints():
    left = np.array([1.0, 2.0, 2.0, NAN])
    mass = np.array([1.0, 1.0, 2.0, 4.0])
    # total 8: before any pour 0; at t = 1 -> 1/8; at 2 -> 4/8; never 1 while a bead is inside
    np.testing.assert_allclose(ds.npm_at_time(left, mass, [0.0, 1.0, 1.5, 2.0, 9.0]),
                               [0.0, 0.125, 0.125, 0.5, 0.5])
    left[3] = 3.0                                 # all poured -> 1
    assert ds.npm_at_time(left, mass, 3.0) == 1.0
    assert ds.npm_at_time(left, mass, 0.5) == 0.0
    assert ds.npm_at_time([NAN, NAN], [1.0, 1.0], 5.0) == 0.0


# ----------------------------------------------------------------- average dose, eq 5.1

def test_average_dose_cluster_vs_naive_mean():
    doses = [10.0, 10.2, 9.8, 10.1, 3.0, 20.0]
    # tol 5 %: {9.8, 10, 10.1, 10.2} fit together (A in [10.2/1.05, 9.8/0.95] = [9.714, 10.316]),
    # 3 and 20 never join them: max count 4, unique included set, its mean 40.1/4 = 10.025 lies in
    # the feasible range -> A = 10.025. The naive mean is 63.1/6 = 10.517.
    a, inc = ds.average_dose(doses, 0.05, return_included=True)
    assert a == pytest.approx(10.025, abs=1e-12)
    np.testing.assert_array_equal(inc, [True, True, True, True, False, False])
    assert abs(np.mean(doses) - a) > 0.4
    np.testing.assert_allclose(ds.normalized_dose(doses, 0.05), np.array(doses) / 10.025)


def test_average_dose_clipped_to_the_feasible_point():
    # tol 0.25: 0.75 admits A in [0.6, 1.0], 1.25 admits A in [1.0, 1.6667]: all four only at
    # A = 1.0 exactly. The included mean 4.5/4 = 1.125 would drop the 0.75 -> A = 1.0.
    a, inc = ds.average_dose([0.75, 1.25, 1.25, 1.25], 0.25, return_included=True)
    assert a == 1.0 and inc.all()


def test_average_dose_tie_breaks():
    # two pairs of 2: {1, 1} has cost 0 at A = 1; {2, 2.2} cost 2 * 0.1^2 = 0.02 at A = 2.1 -> 1
    assert ds.average_dose([2.0, 1.0, 2.2, 1.0], 0.1) == 1.0
    # equal cost 0 for {1, 1} and {2, 2}: the smaller A wins
    assert ds.average_dose([2.0, 2.0, 1.0, 1.0], 0.1) == 1.0
    # empty doses never form the cluster: three zeros, two doses of 5 -> 5
    assert ds.average_dose([5.0, 0.0, 5.0, 0.0, 0.0], 0.1) == 5.0


def test_average_dose_plain_mean_when_all_within_tolerance():
    # 0.9, 1.0, 1.1 with tol 0.2: mean 1.0, all within 20 % -> the ordinary mean
    assert ds.average_dose([0.9, 1.0, 1.1], 0.2) == pytest.approx(1.0, abs=1e-12)


def test_average_dose_matches_brute_force():
    # a fine scan can only reach <= the exact maximum count; the exact answer attains it
    rng = np.random.default_rng(5)
    d = np.concatenate([rng.normal(1.0, 0.04, 30), rng.normal(1.3, 0.02, 25)])
    tol = 0.05
    a, inc = ds.average_dose(d, tol, return_included=True)
    assert np.all(np.abs(d[inc] - a) <= tol * a * (1 + 1e-12))
    grid = np.linspace(0.8, 1.5, 20001)
    counts = (np.abs(d[None, :] - grid[:, None]) <= tol * grid[:, None]).sum(axis=1)
    assert inc.sum() >= counts.max()


# ----------------------------------------------------------------- within a dose, Fig 5.14

def test_cycle_interval_masses():
    # cycle 2.56 s, 8 intervals of 0.32 s; dose 0 starts at 0, dose 1 at 2.56
    s, _ = ds.cycle_windows(2, 2.24, 0.32)
    left = [0.1, 0.5, 0.5, 2.4, 2.56 + 0.7, 2.56 + 2.3, NAN]
    mass = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    out = ds.cycle_interval_masses(left, mass, s, 2.56)
    # 0.1 -> (0, .32] j0; 0.5 -> (.32, .64] j1 (x2: 5); 2.4 -> (2.24, 2.56] j7 (the rest);
    # 3.26 -> phase 0.7 -> (.64, .96] j2; 4.86 -> phase 2.3 -> j7
    expect = np.zeros((2, 8))
    expect[0, 0], expect[0, 1], expect[0, 7] = 1.0, 5.0, 4.0
    expect[1, 2], expect[1, 7] = 5.0, 6.0
    np.testing.assert_allclose(out, expect)
    np.testing.assert_allclose(out.sum(axis=1), ds.dose_masses(left, mass, s, s + 2.56))
    np.testing.assert_allclose(ds.cycle_interval_masses(left, mass, s, 2.56, reduce="sum"),
                               expect.sum(axis=0))
    np.testing.assert_allclose(ds.cycle_interval_masses(left, mass, s, 2.56, reduce="mean"),
                               expect.mean(axis=0))


# ----------------------------------------------------------------- coil region

def test_in_coil_region_and_coil_fraction():
    # axis along x from the origin, radius 1, section 0 <= s <= 2
    pos0 = np.array([[0.5, 0.0, 0.0], [1.5, 0.5, 0.5], [3.0, 0.0, 0.0], [1.0, 2.0, 0.0],
                     [NAN, NAN, NAN]])
    ins0 = coil.in_coil_region(pos0, [0, 0, 0], [2.0, 0, 0], 1.0, 0.0, 2.0)
    np.testing.assert_array_equal(ins0, [True, True, False, False, False])
    # two doses, cycles (0,2], (2,4]; beads 0, 2 leave in dose 0, beads 1, 3 in dose 1, 4 stays
    left = np.array([1.0, 3.0, 1.5, 3.5, NAN])
    mass = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    ins1 = np.array([False, True, False, True, True])     # inside at the start of dose 1
    s, e = ds.cycle_windows(2, 1.0, 1.0)
    r = ds.coil_fraction(left, mass, np.stack([ins0, ins1]), s, e)
    # dose 0: 1 + 3 = 4 kg, from the coil bead 0 (1 kg) -> 0.25; dose 1: 2 + 4 = 6 kg, both in
    # the coil -> 1. Coil mass at start: dose 0 beads 0, 1 = 3 kg; dose 1 beads 1, 3, 4 = 11 kg
    np.testing.assert_allclose(r["dose"], [4.0, 6.0])
    np.testing.assert_allclose(r["from_coil"], [1.0, 6.0])
    np.testing.assert_allclose(r["from_above"], [3.0, 0.0])
    np.testing.assert_allclose(r["fraction_from_coil"], [0.25, 1.0])
    np.testing.assert_allclose(r["coil_mass_at_start"], [3.0, 11.0])
    # a stale "inside" flag of a bead removed before the dose start is not counted
    ins1b = ins1.copy()
    ins1b[0] = True
    r = ds.coil_fraction(left, mass, np.stack([ins0, ins1b]), s, e)
    assert r["coil_mass_at_start"][1] == 11.0


# ----------------------------------------------------------------- volume density, Fig 5.13

def test_volume_density_single_sphere_split_by_cap():
    # sphere r = 1 centred at s = 0, bins [-1, 0.5] and [0.5, 2], cylinder radius 2:
    # cap above the plane h = 0.5: pi h'^2 (3r - h')/3 with h' = 0.5 -> 5 pi / 24;
    # below: 4 pi/3 - 5 pi/24 = 27 pi / 24. Bin volumes pi 2^2 1.5 = 6 pi each
    # -> densities 27/144 = 0.1875 and 5/144.
    rho = coil.volume_density_along_coil([[0.0, 0.3, 0.0]], 1.0, [0, 0, 0], [1, 0, 0], 2.0,
                                       [-1.0, 0.5, 2.0])
    np.testing.assert_allclose(rho, [27.0 / 144.0, 5.0 / 144.0], rtol=1e-12)
    # a centre outside the cylinder is not counted; a rotated axis gives the same numbers
    rho = coil.volume_density_along_coil([[0.0, 0.0, 0.0], [0.0, 3.0, 0.0]], 1.0, [0, 0, 0],
                                       [0, 0, 5.0], 2.0, [-1.0, 0.5, 2.0])
    np.testing.assert_allclose(rho, [27.0 / 144.0, 5.0 / 144.0], rtol=1e-12)


def test_volume_density_wire_excluded_and_whole_sphere():
    # sphere of r 0.5 wholly in bin [0, 2] of a radius-1 cylinder, wire of WR 0.1 on CR 1, P 1:
    # wire per length pi 0.01 sqrt(4 pi^2 + 1); density = (pi/6) / ((pi - wire) * 2)
    w = coil.helix_wire_volume_per_length(1.0, 0.1, 1.0)
    assert w == pytest.approx(np.pi * 0.01 * np.sqrt(4 * np.pi ** 2 + 1), rel=1e-12)
    rho = coil.volume_density_along_coil([[1.0, 0.0, 0.0]], 0.5, [0, 0, 0], [1, 0, 0], 1.0,
                                       [0.0, 2.0], excluded_volume_per_length=w)
    assert rho[0] == pytest.approx((np.pi / 6.0) / ((np.pi - w) * 2.0), rel=1e-12)


# ----------------------------------------------------------------- §5.4 blocking angle

def test_blocking_angle_thesis():
    # atan(15/17) = 41.42 deg (thesis: 41.4 deg)
    assert coil.blocking_angle_deg(23e-3, 8e-3, 17e-3) == pytest.approx(41.4, abs=0.05)
    assert coil.blocking_angle_deg(2.0, 1.0, 1.0) == pytest.approx(45.0, abs=1e-12)


# ----------------------------------------------------------------- residence, FIFO

def test_spearman_by_hand():
    # no ties: d = 0, 1, 1, 0 -> 1 - 6*2/(4*15) = 0.8
    assert discharge.spearman_rho([1, 2, 3, 4], [1, 3, 2, 4]) == pytest.approx(0.8, abs=1e-12)
    # ties: y ranks 1, 3.5, 2, 3.5 -> cov 3, var 5 and 4.5 -> 3/sqrt(22.5) = 2/sqrt(10)
    assert discharge.spearman_rho([1, 2, 3, 4], [1, np.inf, 2, np.inf]) == pytest.approx(
        2.0 / np.sqrt(10.0), abs=1e-12)


def test_fifo_rank_correlation():
    z = np.array([0.01, 0.02, 0.03, 0.04])
    assert discharge.fifo_rank_correlation(z, [1.0, 2.0, 3.0, 4.0])["rho"] == pytest.approx(1.0)  # FIFO
    assert discharge.fifo_rank_correlation(z, [4.0, 3.0, 2.0, 1.0])["rho"] == pytest.approx(-1.0)  # LIFO
    r = discharge.fifo_rank_correlation(z, [1.0, NAN, 2.0, NAN])               # unremoved rank last
    assert r["rho"] == pytest.approx(2.0 / np.sqrt(10.0)) and r["n"] == 4 and r["n_removed"] == 2
    r = discharge.fifo_rank_correlation(z, [1.0, NAN, 2.0, NAN], unremoved="exclude")
    assert r["rho"] == pytest.approx(1.0) and r["n"] == 2
    np.testing.assert_allclose(discharge.residence_times([3.0, NAN], 1.0), [2.0, NAN])
