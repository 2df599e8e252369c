"""Normal impacts against the closed form of the linear spring-dashpot (PLM02 parametrisation):
an isolated contact lasts t_c and rebounds with e exactly; tolerances 1 % (e) and 2 % (t_c) as the
engine issue asks, at dt = t_c / 100."""
import math

import pytest

import numpy as np

from taichi_dem.app.runner import run_scene
from taichi_dem.engine.model import ContactLaw, Model, Particles, Plane
from taichi_dem.engine.simulation import Simulation

from contact_probe import track


def clamped_restitution(e: float) -> float:
    """Restitution when f_n is clamped at >= 0: the pair separates when k xi + c dxi/dt = 0.
    omega = pi / t_c, beta = -ln e / t_c, xi = v0/omega e^(-beta t) sin(omega t) (t_c = 1 here):
    (omega0^2 - 2 beta^2) sin(omega t*) + 2 beta omega cos(omega t*) = 0, first root after the touch."""
    w = math.pi
    b = -math.log(e)
    w0sq = w * w + b * b
    phase = math.pi - math.atan2(2 * b * w, w0sq - 2 * b * b)
    return math.exp(-b * phase / w) * (-math.cos(phase) + b / w * math.sin(phase))


@pytest.mark.parametrize("target", ["plane", "particle"])
@pytest.mark.parametrize("e", [0.1, 0.6, 0.9])
def test_normal_impact_restitution_and_duration(ti_f64, target, e):
    r = run_scene("impact", "head_on" if target == "particle" else "quick",
                  {"restitution": e, "steps_per_contact": 100}, precision="f64", progress=False)
    assert r["normal_restitution"] == pytest.approx(e, rel=0.01)
    assert r["contact_duration"] == pytest.approx(r["prescribed_contact_time"], rel=0.02)
    assert r["n_contacts"] == 1


def test_clamped_normal_force_matches_closed_form(ti_f64):
    e = 0.1
    expect = clamped_restitution(e)
    assert expect > e          # no attraction: it leaves faster than the unclamped contact
    r = run_scene("impact", "head_on", {"restitution": e, "steps_per_contact": 100, "clamp_normal": True},
                  precision="f64", progress=False)
    assert r["normal_restitution"] == pytest.approx(expect, rel=0.01)


def oblique(target, e, mu, vt, vn, n=50, tc=1e-6, clamp=False, x0=0.0, periodic=None, rebuild=False):
    """Sphere (R 3.6 mm) at (vt, 0, -vn) onto the plane z = 0 or onto a resting twin below it, no gravity,
    dt = t_c / n. Returns the tangential relative velocity after / vt, the struck sphere's omega_y R / vt
    and the normal restitution. t_c = 1 us: the overlap (at most v_n t_c / pi = 0.3 um) shortens the
    lever arm R - xi_n / 2 of the contact point by < 1e-4 and the normal of a pair turns by < 1e-3 rad
    while the centres roll on each other; the closed forms are those of point contacts (at t_c = 0.1 ms
    the lever arm alone moves v_t'/v_t by -0.6 %). ``x0``: both spheres' x (m); ``periodic``: (period,
    origin) along x; ``rebuild``: rebuild the neighbour lists after every step (wrapping the positions)."""
    r = 0.0036
    gap = 0.2037 * vn * tc          # first touch 0.185 into a step at n = 50
    pos = [[x0, 0.0, r + gap]] if target == "plane" else [[x0, 0.0, 2 * r + gap], [x0, 0.0, 0.0]]
    vel = [[vt, 0.0, -vn]] + ([] if target == "plane" else [[0.0, 0.0, 0.0]])
    p = Particles(position=pos, radius=[r] * len(pos), half_shaft=0.0, density=2500.0, species=0, velocity=vel)
    law = ContactLaw.uniform(1, e, tc, mu, clamp_normal=clamp)   # k_t / k_n = 2/7, c_t / c_n = 1/2 (c = 0 at e = 1)
    planes = [Plane((0, 0, 0), (0, 0, 1), False, "floor")] if target == "plane" else []
    cell = dict(periodic=(periodic[0], None), periodic_origin=(periodic[1], 0.0)) if periodic else {}
    sim = Simulation(Model(particles=p, contact=law, dt=tc / n, gravity=(0.0, 0.0, 0.0), planes=planes,
                           domain=((-0.02, -0.02, -0.01), (0.02, 0.02, 0.02)), **cell))

    def rel(s, k):
        v = s["velocity_half"]
        return v[0, k] - (0.0 if target == "plane" else v[1, k])

    def gap_of(s):
        x = s["position"]
        d = x[0] - x[1] if target != "plane" else None
        if d is not None and periodic:
            d[0] -= periodic[0] * np.round(d[0] / periodic[0])             # the minimum image
        return [x[0, 2] - r if target == "plane" else np.linalg.norm(d) - 2 * r]

    res = track(sim, gap_of, lambda s: [rel(s, 2)], steps=int(1.2 * n + 0.2 * n + 5),
                each_step=(lambda sim_: sim_.rebuild()) if rebuild else None)
    s = sim.read()
    assert res["touches"][0] == 1
    oblique.last = dict(s=s, res=res)
    return rel(s, 0) / vt, s["angular_velocity"][0, 1] * r / vt, res["restitution"][0]


@pytest.mark.parametrize("target", ["plane", "particle"])
def test_sticking_oblique_impact_reverses_the_contact_point_velocity(ti_f64, target):
    """Chung & Ooi 2011, test 4 in the sticking limit: e = 1, no damping, k_t / k_n = 2/7 and mu large
    enough never to slide (|f_t| / f_n = (2/7) v_t / v_n = 0.14 < mu = 1). The tangential oscillation of
    the contact point (mass 2m/7 against a wall, m/7 for a pair) then has the normal one's frequency, so
    the contact point's tangential velocity reverses in t_c: against the plane v_t' / v_t = 3/7 and
    omega' R / v_t = 10/7; a sphere on a resting twin: relative v_t' / v_t = 3/7, omega_1' R / v_t = 5/7.
    At the default n = 50 (before 2026-12 the spring integrated the velocity estimated at the current
    time and was 2.6 % and 2.3 % off against the plane; it now integrates the leapfrog's half-step
    velocities, like the overlap) within 0.5 %."""
    tang, spin, en = oblique(target, 1.0, 1.0, 0.5, 1.0)
    assert en == pytest.approx(1.0, rel=1e-3)
    assert tang == pytest.approx(3 / 7, rel=5e-3)
    assert spin == pytest.approx(10 / 7 if target == "plane" else 5 / 7, rel=5e-3)


def test_tangential_spring_survives_rebuilds_and_the_periodic_seam(ti_f64):
    """The sticking pair impact with its neighbour lists rebuilt after every step, and again with the
    moving sphere crossing an x-periodic seam in mid-contact (wrapped at the rebuild): the spring is
    carried across both, so the outcome is that of the undisturbed contact (to 1e-9) and the closed form."""
    plain = oblique("particle", 1.0, 1.0, 0.5, 1.0)
    rebuilt = oblique("particle", 1.0, 1.0, 0.5, 1.0, rebuild=True)
    # 0.5 m/s: 0.1 um to the touch, 0.5 um in contact; the seam at x = 0.02 is crossed after 0.6 us
    seam = oblique("particle", 1.0, 1.0, 0.5, 1.0, x0=0.02 - 4e-7, periodic=(0.04, -0.02), rebuild=True)
    assert rebuilt == pytest.approx(plain, rel=1e-9, abs=1e-12)
    x = oblique.last["s"]["position"][:, 0]
    assert x[0] < -0.02 + 1e-6 < 0.02 - 1e-6 < x[1]                   # sphere 0 was wrapped across the seam
    assert seam == pytest.approx(plain, rel=1e-9, abs=1e-12)
    assert seam[0] == pytest.approx(3 / 7, rel=5e-3) and seam[1] == pytest.approx(5 / 7, rel=5e-3)


@pytest.mark.parametrize("target", ["plane", "particle"])
@pytest.mark.parametrize("e", [1.0, 0.6])
def test_gross_sliding_oblique_impact_takes_mu_times_the_normal_impulse(ti_f64, target, e):
    """Chung & Ooi 2011, test 4 in the gross-sliding limit (mu = 0.1, v_t = 1.5 v_n: the contact point
    slides throughout): the tangential impulse is mu times the normal one, Delta v_t = mu (1 + e) v_n
    (relative velocity; against the plane), omega' = 5 mu (1 + e) v_n / (2 R) (plane) and half of it for
    each of two spheres. With damping (e = 0.6) the unclamped normal force turns attractive just before
    release, and friction takes mu |f_n| there as well: the closed form then holds for (1 + e) replaced
    by the impulse it measures, 1 + e + 2 x the attractive part, so e = 0.6 is checked with the
    normal force clamped (f_n >= 0) and the measured e. Within 1 % at n = 50."""
    vt, vn, mu = 1.5, 1.0, 0.1
    tang, spin, en = oblique(target, e, mu, vt, vn, clamp=e < 1)
    dv = mu * (1 + en) * vn
    assert (1 - tang) * vt == pytest.approx(dv, rel=1e-2)
    assert spin * vt == pytest.approx(2.5 * dv if target == "plane" else 1.25 * dv, rel=1e-2)


def test_impact_scene_and_convergence_report_the_tangential_observables(ti_f64):
    # the oblique preset at t_c = 1 us (point contact): the scene's observables against 3/7 and 10/7
    r = run_scene("impact", "oblique", {"contact_time": 1e-6}, precision="f64", progress=False)
    assert r["tangential_restitution"] == pytest.approx(3 / 7, rel=5e-3)
    assert r["spin_ratio"] == pytest.approx(10 / 7, rel=5e-3)
    from taichi_dem.app.convergence import run_convergence

    rep = run_convergence("impact", ns=(10, 20), precisions=("f64",), progress=False)
    assert {"tangential_restitution", "spin_ratio"} <= set(rep["reference"]["values"])
    assert rep["reference"]["values"]["tangential_restitution"] == pytest.approx(3 / 7, rel=1e-2)
    assert rep["rows"][0]["errors"]["tangential_restitution"] < 5e-3
