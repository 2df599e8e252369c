"""The canister's walls in the engine (engine/canister_walls.py): the dose schedule of a turning wall,
sinks, and the helix coil conveying a bead, each against a closed form."""
import math

import numpy as np
import pytest
import taichi as ti

from helpers import model, particles
from taichi_dem.engine import Plane, Simulation
from taichi_dem.engine.moving_walls import Coil, Rotation, Sink

# the thesis' dose: 2.24 s at 90 rpm, 0.32 s at rest (§5.5.2), three cycles from t = 0.5 s
DOSE = Rotation(90.0, on_time=2.24, off_time=0.32, start_time=0.5, cycles=3)


def turned_by_hand(t: float) -> float:
    """Seconds of turning by time t for DOSE, written out cycle by cycle."""
    total = 0.0
    for k in range(3):
        a = 0.5 + k * 2.56
        total += min(max(t - a, 0.0), 2.24)
    return total


def test_rotation_schedule_host_matches_hand_count():
    for t in np.linspace(-1.0, 10.0, 2201):
        assert DOSE.turning_time(t) == pytest.approx(turned_by_hand(t), abs=1e-12)
    assert DOSE.angle(100.0) == pytest.approx(3 * 3.36 * 2 * math.pi, rel=1e-12)   # 3.36 turns a dose
    assert DOSE.is_turning(0.6) and not DOSE.is_turning(2.9) and not DOSE.is_turning(9.0)


def _coil(rotation=None, **kw):
    args = dict(origin=(0.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0), coil_radius=0.010, pitch=0.0095, length=0.134,
                wire_radius=0.001, handed=-1, rotation=rotation)
    args.update(kw)
    return Coil(**args)


def test_rotation_state_in_the_kernel_matches_the_host(ti_f64):
    parts = particles([[0.05, 0.0, 0.05]], 0.001)
    sim = Simulation(model(parts, coils=[_coil(DOSE)], domain=((-0.01, -0.02, -0.02), (0.15, 0.02, 0.07))))
    times = np.linspace(0.0, 9.0, 577)
    out = ti.field(ti.f64, shape=(len(times), 2))
    tf = ti.field(ti.f64, shape=len(times))
    tf.from_numpy(times)

    @ti.kernel
    def probe():
        for k in range(len(times)):
            ang, speed = sim.rotation_state(ti.static(sim.coils[0].rot), tf[k])
            out[k, 0] = ang
            out[k, 1] = speed
    probe()
    got = out.to_numpy()
    for k, t in enumerate(times):
        want = (DOSE.angle(t)) % (2 * math.pi)
        d = (got[k, 0] - want + math.pi) % (2 * math.pi) - math.pi
        assert abs(d) < 1e-9, t
        assert got[k, 1] == pytest.approx(DOSE.omega if DOSE.is_turning(t) else 0.0, abs=1e-12), t


def test_sink_takes_a_falling_sphere_out_when_its_centre_enters(ti_f64):
    """Free fall from z0 = 0.1 m into a sink whose top is at z = 0.05 m: taken out at the step after
    t* = sqrt(2 (z0 - 0.05) / g), to one time step; it stays where it was taken out."""
    parts = particles([[0.0, 0.0, 0.1]], 0.001)
    m = model(parts, e=0.6, tc=1e-4, n=20, sinks=[Sink((-0.01, -0.01, -1.0), (0.01, 0.01, 0.05))],
              domain=((-0.02, -0.02, -0.05), (0.02, 0.02, 0.12)))
    sim = Simulation(m)
    sim.step(int(0.15 / sim.dt))
    s = sim.read()
    t_star = math.sqrt(2 * 0.05 / 9.81)
    removed = float(sim.removed_at.to_numpy()[0])
    assert not s["alive"][0]
    assert removed == pytest.approx(t_star, abs=1.01 * sim.dt)
    assert s["position"][0, 2] == pytest.approx(0.05, abs=9.81 * t_star * sim.dt * 1.01)


def test_without_a_sink_the_sphere_stays(ti_f64):
    """Control for the test above: the same fall with the sink elsewhere keeps the sphere alive."""
    parts = particles([[0.0, 0.0, 0.1]], 0.001)
    m = model(parts, e=0.6, tc=1e-4, n=20, sinks=[Sink((0.5, 0.5, -1.0), (0.6, 0.6, 0.05))],
              domain=((-0.02, -0.02, -0.05), (0.02, 0.02, 0.12)))
    sim = Simulation(m)
    sim.step(int(0.15 / sim.dt))
    assert sim.read()["alive"][0] and sim.removed_at.to_numpy()[0] == -1.0


def _groove_model(rpm, handed=-1):
    """A bead of radius 1 mm at the bottom of a 90° V groove along x, under a coil (axis x at z = 0,
    CR 10 mm, WR 1 mm, P 9.5 mm): the bead's centre is on the wire's centre radius, 10 mm below the
    axis, half a pitch from the wire where it crosses the groove's bottom at phase 0 (the wire is at
    the bottom, angle -pi/2 of the frame (u, v) = (y, z), where handed 2 pi s / P = -pi/2 + 2 pi k)."""
    r, P = 0.001, 0.0095
    zb = -0.010 - r * math.sqrt(2.0)
    c = math.sqrt(0.5)
    planes = [Plane((0.0, 0.0, zb), (0.0, c, c), False, "groove0"), Plane((0.0, 0.0, zb), (0.0, -c, c), False,
                                                                           "groove1")]
    s_wire = P * ((-0.25 * handed) % 1.0) + 5 * P
    parts = particles([[s_wire + 0.5 * P, 0.0, -0.010]], r, density=2500.0)
    rot = Rotation(rpm, start_time=0.05) if rpm else None
    return model(parts, e=0.5, tc=1e-3, mu=0.3, n=20, planes=planes, coils=[_coil(rot, handed=handed)],
                 domain=((-0.01, -0.02, -0.02), (0.15, 0.02, 0.02)))


@pytest.mark.parametrize("handed, sign", [(-1, 1.0), (1, -1.0)])
def test_coil_conveys_a_bead_one_pitch_per_turn(ti_f32, handed, sign):
    """At the bottom of the groove the bead cannot go round with the wire: each turn the wire's flank
    sweeps past it once and pushes it one pitch along the axis, toward +x for a left-handed coil
    turning at rpm > 0 (toward -x right-handed): after 2 turns at 30 rpm (4 s) it has moved 2 P, to
    within half a pitch (where in its gap the wire leaves it)."""
    m = _groove_model(30.0, handed=handed)
    sim = Simulation(m)
    x0 = float(sim.read()["position"][0, 0])
    sim.step(int(0.05 / sim.dt))                  # settle, coil at rest
    x1 = float(sim.read()["position"][0, 0])
    assert abs(x1 - x0) < 1e-4
    sim.step(int(4.0 / sim.dt))
    x2 = float(sim.read()["position"][0, 0])
    assert sign * (x2 - x1) == pytest.approx(2 * 0.0095, abs=0.5 * 0.0095)


def test_a_coil_at_rest_does_not_move_the_bead(ti_f32):
    """Control: the same groove and coil at 0 rpm, 4 s: the bead stays within 0.1 mm."""
    sim = Simulation(_groove_model(0.0))
    x0 = float(sim.read()["position"][0, 0])
    sim.step(int(4.0 / sim.dt))
    assert abs(float(sim.read()["position"][0, 0]) - x0) < 1e-4


# ------------------------------------------------------------------------------------- mesh walls
def _rolling(floor, n_steps=30000):
    """A sphere (r 2 mm) launched along a floor at z = 0 at 0.3 m/s with back spin, sliding then rolling
    across it under gravity, friction 0.5, for 0.3 s; positions and spins every 1000 steps."""
    from taichi_dem.engine.moving_walls import Mesh
    parts = particles([[0.01, 0.013, 0.002 - 1e-6]], 0.002, density=2500.0, velocity=[[0.3, 0.05, 0.0]],
                      angular_velocity=[[0.0, -40.0, 10.0]])
    kw = dict(planes=[Plane((0, 0, 0), (0, 0, 1), False, "floor")]) if floor is None else dict(
        meshes=[Mesh(*floor, name="floor")])
    sim = Simulation(model(parts, e=0.6, tc=2e-4, mu=0.5, n=20, domain=((-0.01, -0.01, -0.01), (0.12, 0.05, 0.03)),
                           **kw))
    out = []
    for _ in range(n_steps // 1000):
        sim.step(1000)
        s = sim.read()
        out.append(np.concatenate([s["position"][0], s["angular_velocity"][0]]))
    return np.array(out)


def test_a_sphere_rolling_across_a_tessellated_plane_feels_the_analytic_plane(ti_f64):
    """Irregular triangles (random diagonals, jittered vertices, 2-12 mm), the sphere crossing dozens
    of edges and vertices while it slides and rolls: its track and spin equal the analytic plane's to
    1e-9 (f64 round-off of the closest points; a second contact at an edge, or a spring reset when the
    contact moves to the next triangle, would show at 1e-4 and more)."""
    from taichi_dem.engine.walls.mesh_shapes import plane_mesh
    rng = np.random.default_rng(3)
    floor = plane_mesh((-0.01, -0.01, 0.0), (0.13, 0.0, 0.0), (0.0, 0.06, 0.0), 16, 7, jitter=0.15, rng=rng)
    a, b = _rolling(None), _rolling(floor)
    assert a[-1, 0] > 0.05                  # it went a long way: across many triangles
    assert np.max(np.abs(a - b)) < 1e-9


def test_the_track_check_sees_a_spring_reset(ti_f64, monkeypatch):
    """Control for the test above: with springs that restart at every step (no history) the
    tessellated run leaves the analytic track by far more than the tolerance."""
    import taichi_dem.engine.canister_walls as cw
    from taichi_dem.engine.walls.mesh_shapes import plane_mesh
    rng = np.random.default_rng(3)
    floor = plane_mesh((-0.01, -0.01, 0.0), (0.13, 0.0, 0.0), (0.0, 0.06, 0.0), 16, 7, jitter=0.15, rng=rng)
    monkeypatch.setattr(cw, "SPRING_MATCH_COS", 2.0)      # no slot ever matches: a new spring each step
    a, b = _rolling(None), _rolling(floor)
    assert np.max(np.abs(a - b)) > 1e-6


def test_a_sphere_at_rest_in_a_tessellated_tube_sits_where_the_polygon_puts_it(ti_f64):
    """A sphere (r 2 mm) in a vertical tube of radius 11.5 mm made of 24 facets, pushed against it by
    gravity along -x onto the middle of a facet: at rest its centre is at the facet's distance from
    the axis R cos(pi/24) minus r plus the static overlap m g / k, the analytic cylinder's rest position
    R - r + m g / k moved by the sagitta R (1 - cos(pi/24)); both to 1e-9 m."""
    from taichi_dem.engine import Cylinder
    from taichi_dem.engine.moving_walls import Mesh
    from taichi_dem.engine.walls.mesh_shapes import tube_mesh
    R, r, n = 0.0115, 0.002, 24
    v, f = tube_mesh((0.0, 0.0, -0.02), (0.0, 0.0, 1.0), R, 0.04, n, 2)
    ang = np.arctan2(v[:, 1], v[:, 0])
    # the facet whose middle faces -x: turn the tube so that two vertices sit at +-pi/n about -x
    turn = math.pi + math.pi / n - np.sort(np.mod(ang, 2 * math.pi))[0]
    c, s_ = math.cos(turn), math.sin(turn)
    v = v @ np.array([[c, s_, 0.0], [-s_, c, 0.0], [0.0, 0.0, 1.0]])
    results = []
    for walls in (dict(cylinder=Cylinder((0.0, 0.0), R, False)), dict(meshes=[Mesh(v, f, name="tube")])):
        parts = particles([[-(R - r) + 1e-4, 0.0, 0.0]], r, density=2500.0)
        sim = Simulation(model(parts, e=0.3, tc=1e-4, mu=0.5, n=20, gravity=(-9.81, 0.0, 0.0),
                               domain=((-0.013, -0.013, -0.03), (0.013, 0.013, 0.03)), **walls))
        sim.step(40000)
        results.append(sim.read()["position"][0])
    m = 2500.0 * 4.0 / 3.0 * math.pi * r ** 3
    k = m * (math.pi ** 2 + math.log(0.3) ** 2) / 1e-4 ** 2
    analytic, tess = results
    assert analytic[0] == pytest.approx(-(R - r) - m * 9.81 / k, abs=1e-9)
    assert tess[0] == pytest.approx(-(R * math.cos(math.pi / n) - r) - m * 9.81 / k, abs=1e-9)
    assert abs(tess[1]) < 1e-9 and abs(analytic[1]) < 1e-9


def test_a_disc_gate_stops_what_it_covers_until_it_opens(ti_f64):
    """A disc wall (radius 5 mm, facing -x at x = 0, open from t = 0.05 s): a sphere flying at it along
    the disc's axis bounces back (e 0.9 up to 1 %); one flying 8 mm off the axis passes; after the gate
    opens the first passes too."""
    def fly(y0, until):
        parts = particles([[-0.004, y0, 0.0]], 0.001, velocity=[[0.5, 0.0, 0.0]])
        gate = Plane((0.0, 0.0, 0.0), (-1.0, 0.0, 0.0), False, "gate", until=until, extent=0.005)
        sim = Simulation(model(parts, e=0.9, tc=1e-4, n=50, gravity=(0.0, 0.0, 0.0), planes=[gate],
                               domain=((-0.02, -0.02, -0.02), (0.03, 0.02, 0.02))))
        sim.step(int(0.02 / sim.dt))
        return sim.read()["velocity"][0, 0]
    assert fly(0.0, 1.0) == pytest.approx(-0.45, rel=0.01)
    assert fly(0.008, 1.0) == pytest.approx(0.5, rel=1e-9)
    assert fly(0.0, 0.001) == pytest.approx(0.5, rel=1e-9)


def test_a_sphere_touching_more_mesh_features_than_it_has_slots_stops_the_run(ti_f64):
    """A sphere (r 2 mm) settling into a pit of six facets 45 degrees steep touches all six (their
    normals 41 degrees apart: six separate contacts, more than K = 4): the health check stops the run
    with one line naming the mesh, instead of dropping two contacts."""
    from taichi_dem.engine import RunawayError
    from taichi_dem.engine.moving_walls import Mesh
    ang = np.arange(6) * math.pi / 3
    ring = np.stack([0.01 * np.cos(ang), 0.01 * np.sin(ang), np.full(6, 0.01)], axis=1)
    verts = np.vstack([[0.0, 0.0, 0.0], ring])
    faces = np.array([[0, 1 + k, 1 + (k + 1) % 6] for k in range(6)])
    parts = particles([[0.0, 0.0, 0.003]], 0.002)      # 0.656 z = 1.97 mm from each facet: touching all six
    sim = Simulation(model(parts, e=0.3, tc=1e-4, n=20, meshes=[Mesh(verts, faces, name="pit")],
                           domain=((-0.015, -0.015, -0.005), (0.015, 0.015, 0.02))))
    sim.step(400)
    with pytest.raises(RunawayError, match="mesh pit: a sphere touched 6 of its features"):
        sim.check_health()


def test_a_broken_mesh_is_refused_when_the_model_is_validated():
    """Two triangles sharing an edge but wound opposite ways (normals to both sides): ParameterError from
    Model.validate, before any Taichi field exists."""
    from taichi_dem.engine import ParameterError
    from taichi_dem.engine.moving_walls import Mesh
    verts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float) * 0.01
    faces = np.array([[0, 1, 2], [1, 2, 3]])          # the second runs along the shared edge 1-2 the same way
    m = model(particles([[0.002, 0.002, 0.003]], 0.001), meshes=[Mesh(verts, faces, name="bad")],
              domain=((-0.01, -0.01, -0.01), (0.02, 0.02, 0.02)))
    with pytest.raises(ParameterError, match="bad: inconsistent winding"):
        m.validate()


def test_particles_generated_inside_a_sink_are_refused():
    """A sink that holds a particle at the start would take it out at once, unseen: refused in one line."""
    from taichi_dem.engine import ParameterError
    m = model(particles([[0.0, 0.0, 0.01], [0.05, 0.0, 0.01]], 0.001), sinks=[Sink((0.04, -1, -1), (1, 1, 1), "s")],
              domain=((-0.02, -0.02, -0.02), (0.07, 0.02, 0.02)))
    with pytest.raises(ParameterError, match="1 particles generated inside sink 's'"):
        m.validate()


def _turning_plate(rotation):
    """A square plate (20 mm, 8 x 8 irregular facets) in the plane y = 0, normal +y, about the x axis
    through the origin; a sphere (r 1 mm) 4 mm above the origin, 2 mm off the plate; gravity along -z."""
    from taichi_dem.engine.moving_walls import Mesh
    from taichi_dem.engine.walls.mesh_shapes import plane_mesh
    v, f = plane_mesh((-0.01, 0.0, 0.01), (0.02, 0.0, 0.0), (0.0, 0.0, -0.02), 8, 8, jitter=0.1,
                      rng=np.random.default_rng(1))       # e1 x e2 = +y: the normal
    plate = Mesh(v, f, name="plate", origin=(0.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0), rotation=rotation)
    parts = particles([[0.0, 0.002, 0.004]], 0.001)
    return Simulation(model(parts, e=0.3, tc=1e-4, mu=0.5, n=20, meshes=[plate],
                            domain=((-0.015, -0.015, -0.015), (0.015, 0.015, 0.015))))


def test_a_turning_mesh_is_where_its_rotation_puts_it(ti_f64):
    """The plate turns +90 deg about x in its first 10 ms (1 500 rpm, then at rest): +y turns into +z,
    so it becomes the floor z = 0 under the sphere, which falls onto it and rests at z = r - m g / k
    (to 1e-9 m). Control: the plate that does not turn is no floor; the sphere falls past it."""
    sim = _turning_plate(Rotation(1500.0, on_time=0.01, off_time=1e9))
    sim.step(int(0.1 / sim.dt))
    m = 1000.0 * 4.0 / 3.0 * math.pi * 0.001 ** 3
    k = m * (math.pi ** 2 + math.log(0.3) ** 2) / 1e-4 ** 2
    s = sim.read()
    assert s["position"][0, 2] == pytest.approx(0.001 - m * 9.81 / k, abs=1e-9)
    assert abs(s["position"][0, 1] - 0.002) < 1e-9 and np.linalg.norm(s["velocity"][0]) < 1e-6
    still = _turning_plate(None)
    still.step(int(0.1 / still.dt))
    assert still.read()["position"][0, 2] < -0.02


@pytest.mark.parametrize("friction", [0.1, 0.3, None])
def test_the_wire_drags_a_resting_bead_with_its_own_friction(ti_f64, friction):
    """A bead (r 1 mm) resting on top of the wire of a coil whose axis is horizontal; the coil starts
    turning at 60 rpm, so the wire slides under the bead (0.069 m/s at the contact) and, while it slides,
    pulls it sideways at a = mu N / m = mu g cos(beta), beta the wire's pitch angle at the contact
    (the normal leans along the axis by it), with mu the coil's own friction when given, else the
    wall friction (0.5). Measured over 3 ms from the start, before the bead rolls with the wire."""
    r, P, CR, WR = 0.001, 0.0095, 0.010, 0.001
    s = np.linspace(0.04, 0.04 + P, 20001)
    z = CR * np.sin(-2 * math.pi * s / P)            # centre line height: handed -1, phase 0, frame (y, z)
    s_top = float(s[np.argmax(z)])
    parts = particles([[s_top, 0.0, CR + WR + r - 2e-7]], r, density=2500.0)
    coil = _coil(Rotation(60.0, start_time=0.01), friction=friction)
    m = model(parts, e=0.5, tc=1e-4, mu=0.5, n=20, coils=[coil], domain=((-0.01, -0.02, -0.02), (0.15, 0.02, 0.03)))
    sim = Simulation(m)
    sim.step(int(round(0.0101 / sim.dt)))
    v0 = sim.read()["velocity"][0]
    sim.step(int(round(0.003 / sim.dt)))
    v1 = sim.read()["velocity"][0]
    mu = 0.5 if friction is None else friction
    beta = math.atan(P / (2 * math.pi * (CR + WR)))
    a = math.hypot(v1[1] - v0[1], 0.0) / 0.003
    assert a == pytest.approx(mu * 9.81 * math.cos(beta), rel=0.05)


@pytest.mark.parametrize("give_way", [False, True])
def test_a_wire_that_gives_way_pushes_no_harder_than_its_yield_force(ti_f64, give_way):
    """A bead (r 1 mm) at rest on the top of a resting coil's wire, where the contact normal is
    vertical. A rigid wire holds it (no speed); a wire that gives way at half the bead's weight
    (Coil.yield_force) lets it sink through at g / 2, the damping of the contact included."""
    r, CR, WR, e, tc = 0.001, 0.010, 0.001, 0.5, 1e-4
    P = 0.0095
    s_top = 0.75 * P                                   # handed -1, phase 0: the centre line's top (z = CR)
    parts = particles([[s_top, 0.0, CR + WR + r - 1e-9]], r, density=2500.0)
    weight = 2500.0 * 4.0 / 3.0 * math.pi * r ** 3 * 9.81
    m = model(parts, e=e, tc=tc, mu=0.5, n=20, coils=[_coil(yield_force=0.5 * weight if give_way else None)],
              domain=((-0.01, -0.02, -0.02), (0.15, 0.02, 0.03)))
    sim = Simulation(m)
    sim.step(int(round(0.002 / sim.dt)))               # the impact's transient dies out (e 0.5)
    v0 = sim.read()["velocity"][0]
    sim.step(int(round(0.002 / sim.dt)))
    v1 = sim.read()["velocity"][0]
    a = (v1[2] - v0[2]) / 0.002
    if give_way:
        assert a == pytest.approx(-0.5 * 9.81, rel=1e-3)
    else:
        assert abs(a) < 1e-3 * 9.81 and abs(v1[2]) < 1e-5
    assert abs(v1[0]) < 1e-6 and abs(v1[1]) < 1e-6        # the normal is vertical: no push along the wire


def test_a_yield_force_that_is_not_positive_is_refused():
    from taichi_dem.engine import ParameterError
    with pytest.raises(ParameterError, match="yield_force"):
        _coil(yield_force=0.0).validate()


def test_the_canister_coil_yields_at_the_smallest_bead_pressed_by_a_quarter_radius():
    """coil_yield_force: k_n r_min / 4 of the smallest bead of Table 5.1 (0.75 mm), k_n = m (pi^2 +
    ln^2 e) / t_c^2, here by hand for the DosG11 values at t_c 5e-4 s: 0.0330 N."""
    from taichi_dem.scenes import canister as C
    v = {p.name: p.default for p in C.PARAMS}
    v.update(C.PRESETS["DosG11"], contact_time=5e-4)
    m = 2500.0 * 4.0 / 3.0 * math.pi * 0.00075 ** 3
    k = m * (math.pi ** 2 + math.log(0.95) ** 2) / 5e-4 ** 2
    assert C.coil_yield_force(v, 0.00075) == pytest.approx(k * 0.25 * 0.00075, rel=1e-12)
    assert C.coil_yield_force(v, 0.00075) == pytest.approx(0.0330, abs=5e-4)


def test_skipping_beads_far_from_the_wire_changes_nothing(ti_f32, monkeypatch):
    """A bead is searched against the coil again only once it and the wire together may have moved
    its free distance (canister_walls.COIL_SKIP): the quick canister's first 0.4 s (0.24 s of turning)
    must be bit for bit the run that searches every bead at every step. Control: a skip allowed 20
    times the free distance changes the run."""
    from taichi_dem.engine import canister_walls
    from taichi_dem.scenes import canister as C

    v = {p.name: p.default for p in C.PARAMS}
    v.update(C.PRESETS["quick"])

    def run(skip, safety=canister_walls.COIL_SKIP_SAFETY):
        monkeypatch.setattr(canister_walls, "COIL_SKIP", skip)
        monkeypatch.setattr(canister_walls, "COIL_SKIP_SAFETY", safety)
        sim = Simulation(C.build(v, np.random.default_rng(0)))
        sim.step(int(round(0.4 / sim.dt)))
        s = sim.read()
        return s["position"], s["angular_velocity"]

    x0, w0 = run(False)
    x1, w1 = run(True)
    assert np.array_equal(x0, x1) and np.array_equal(w0, w1)
    x2, _ = run(True, 20.0)
    assert not np.array_equal(x0, x2)
