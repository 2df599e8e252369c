"""Per-species contact tables (ContactLaw with S = 2): every pair of species and every species
against the wall gets its own (e, t_c) from the tables, whichever of the two particles owns the pair.

Closed form of the linear spring-dashpot in the PLM02 parametrisation (contact.py): an isolated
normal impact, m_eff = m1 m2 / (m1 + m2) (wall: m), k_n = m_eff (pi^2 + ln^2 e) / t_c^2,
c_n = -2 m_eff ln e / t_c, lasts exactly t_c and rebounds with -v_n'/v_n = e. Six impacts run side
by side in one model (no gravity): A onto B, B onto A (with the lower-numbered particle of the
other species, so that the table is read as [A, B] and as [B, A]), A onto A, B onto B, A and B
onto the floor. dt = t_c,min / 100; measured: e and t_c within 1e-4 (asserted: 1e-3)."""
import numpy as np
import pytest

from taichi_dem.engine.model import ContactLaw, Model, Particles, Plane
from taichi_dem.engine.params import ParameterError
from taichi_dem.engine.simulation import Simulation

from contact_probe import track

A, B = 0, 1
E = np.array([[0.9, 0.5], [0.5, 0.3]])            # restitution, particle-particle
TC = np.array([[1.0e-4, 2.0e-4], [2.0e-4, 3.0e-4]])   # contact time (s)
WALL_E = np.array([0.7, 0.4])
WALL_TC = np.array([1.5e-4, 2.5e-4])
RADIUS = {A: 0.002, B: 0.003}                      # m
DENSITY = {A: 1000.0, B: 2500.0}                   # kg/m^3
# (moving species, struck species or None for the floor); the moving particle comes first in the
# particle list except for "B onto A", where the struck A comes first
CASES = [(A, B), (B, A), (A, A), (B, B), (A, None), (B, None)]
SPEED = 1.0     # m/s
GAP = 2e-5      # m at the start


def law(**kw):
    return ContactLaw(E.copy(), TC.copy(), np.zeros((2, 2)), WALL_E.copy(), WALL_TC.copy(), np.zeros(2), **kw)


def build():
    pos, rad, sp, vel, pairs = [], [], [], [], []
    for k, (mover, target) in enumerate(CASES):
        x = 0.04 * k
        if target is None:
            pos.append([x, 0.0, RADIUS[mover] + GAP])
            rad.append(RADIUS[mover]); sp.append(mover); vel.append([0.0, 0.0, -SPEED])
            pairs.append((len(pos) - 1, None))
            continue
        zlow, zhigh = 0.03, 0.03 + RADIUS[mover] + RADIUS[target] + GAP
        moving = ([x, 0.0, zhigh], RADIUS[mover], mover, [0.0, 0.0, -SPEED])
        struck = ([x, 0.0, zlow], RADIUS[target], target, [0.0, 0.0, 0.0])
        first, second = (struck, moving) if (mover, target) == (B, A) else (moving, struck)
        for p, r, s, v in (first, second):
            pos.append(p); rad.append(r); sp.append(s); vel.append(v)
        i1 = len(pos) - 2
        pairs.append((i1 + 1, i1) if first is struck else (i1, i1 + 1))
    parts = Particles(position=np.array(pos), radius=np.array(rad), half_shaft=0.0,
                      density=np.array([DENSITY[s] for s in sp]), species=np.array(sp), velocity=np.array(vel))
    model = Model(particles=parts, contact=law(), dt=TC.min() / 100, gravity=(0.0, 0.0, 0.0),
                  planes=[Plane((0, 0, 0), (0, 0, 1), False, "floor")],
                  domain=((-0.01, -0.01, -0.001), (0.04 * len(CASES), 0.01, 0.05)))
    return model, pairs


def test_each_species_pair_and_species_wall_gets_its_own_restitution_and_contact_time(ti_f64):
    model, pairs = build()
    sim = Simulation(model)
    assert not sim.is_uniform_law                     # the table branch is the one compiled
    r = model.particles.radius

    def gaps(s):
        x = s["position"]
        return [x[i, 2] - r[i] if j is None else np.linalg.norm(x[i] - x[j]) - r[i] - r[j] for i, j in pairs]

    def speeds(s):   # normal separation speed of the moving particle from its target
        v = s["velocity_half"]
        return [v[i, 2] if j is None else v[i, 2] - v[j, 2] for i, j in pairs]

    res = track(sim, gaps, speeds, steps=int(round((GAP / SPEED + 1.2 * TC.max()) / model.dt)))
    e_want = [E[m, t] if t is not None else WALL_E[m] for m, t in CASES]
    tc_want = [TC[m, t] if t is not None else WALL_TC[m] for m, t in CASES]
    assert list(res["touches"]) == [1] * len(CASES)
    for k, case in enumerate(CASES):
        assert res["restitution"][k] == pytest.approx(e_want[k], rel=1e-3), case
        assert res["duration"][k] == pytest.approx(tc_want[k], rel=1e-3), case


def test_an_asymmetric_pair_table_is_refused():
    bad = E.copy()
    bad[0, 1] = 0.8
    with pytest.raises(ParameterError, match="symmetric"):
        ContactLaw(bad, TC.copy(), np.zeros((2, 2)), WALL_E, WALL_TC, np.zeros(2)).validate()

