"""The canister scene (thesis ch. 5) on its quick preset: the coil doses, the mass is accounted for to
the bead, nothing pours while the coil rests; and bad geometry is refused before anything compiles."""
import math

import h5py
import numpy as np
import pytest

from taichi_dem.analysis.dosing import cycle_windows, dose_masses
from taichi_dem.app import run_scene
from taichi_dem.app.cli import main as cli_main


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("canister") / "quick.h5")
    r = run_scene("canister", "quick", out=out, progress=False, frames_every=0.08)   # a frame at the settle end
    with h5py.File(out, "r") as f:
        left = f["particles/left_time"][()]
        mass = f["particles/mass"][()]
        species, radius = f["particles/species"][()], f["particles/radius"][()]
    return r, left, mass, species, radius


def test_species_are_the_radius_classes_of_table_5_1(quick):
    """Species k is Table 5.1's radius class k (the doses by species are doses by size)."""
    from taichi_dem.scenes.angle_of_repose import MIX_RADII
    _, _, _, species, radius = quick
    for k, rk in enumerate(MIX_RADII):
        assert np.allclose(radius[species == k], rk, rtol=1e-6, atol=0)
    assert len(np.unique(species)) == len(MIX_RADII)


def test_quick_canister_doses_and_accounts_for_every_bead(quick):
    r, left, mass, _, _ = quick
    assert r["n_doses"] == 2 and max(r["dose_mass"]) > 0          # the coil conveys beads out
    gone = np.isfinite(left)
    assert r["particles_left"] == int(gone.sum()) > 0
    # mass in = inside + out, and the doses are exactly the masses of the beads that left in their cycles
    assert math.fsum(mass) == pytest.approx(r["mass_in"], rel=1e-15)
    assert r["mass_out"] == pytest.approx(math.fsum(mass[gone]), rel=1e-12)
    starts, ends = cycle_windows(2, 0.56, 0.24, t_start=0.16)
    assert np.allclose(r["dose_mass"], dose_masses(left, mass, starts, ends, atol=1e-6), rtol=0, atol=1e-15)
    assert math.fsum(r["dose_mass"]) == pytest.approx(r["mass_out"], rel=1e-12)   # none left before dosing
    assert r["dose_npm"][-1] == pytest.approx(r["mass_out"] / r["mass_in"], rel=1e-9)


def test_nothing_pours_while_the_gate_is_closed_or_the_flow_has_stopped(quick):
    """No bead leaves during the filling (exit gate closed, coil at rest) nor in the last 0.1 s of the
    final rest, once the beads set moving by the coil have come to rest (0.14 s after it stopped)."""
    r, left, mass, _, _ = quick
    t = left[np.isfinite(left)]
    assert t.min() > 0.16
    assert not np.any(t > r["sim_time"] - 0.1)


@pytest.mark.parametrize("setting, words", [
    (["coil_radius=0.011"], "does not fit the throat"),
    (["pitch=0.0019"], "not above the wire diameter"),
    (["fill_mass=5"], "do not fit above the throat"),
    (["geometry=/nonexistent/canister.stl"], "no such file"),
    (["coil_length=0.2"], "reaches past the outlet"),
    # the thesis' 479 g at t_c 1 ms: its top beads land at 1.8 m/s, 0.12 D_min a step; it was stopped
    # by the run-time guard at t = 0.16 s, after the fill and the compile
    (["fill_mass=0.479", "contact_time=1e-3"], "of the smallest bead's diameter in a step"),
])
def test_bad_canister_is_refused_in_one_line(capsys, monkeypatch, setting, words):
    from taichi_dem.engine import runtime

    def refuse(*a, **k):
        raise AssertionError("Taichi initialised for an input that should be refused first")
    monkeypatch.setattr(runtime, "init", refuse)
    args = ["run", "canister", "--preset", "quick", "--out", "/tmp/never.h5", "--overwrite"]
    for s in setting:
        args += ["--set", s]
    assert cli_main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err


def test_analyze_draws_the_canister_figures_from_the_run_file(quick, tmp_path, capsys):
    """Fig 5.10, 5.13, 5.14 next to the run; its doses recomputed from the file equal the run's JSON;
    --doses (Fig 5.11) over two runs."""
    import json
    import os
    import shutil

    from taichi_dem.app.canister_figures import read_doses
    r = quick[0]
    run = str(tmp_path / "q.h5")
    shutil.copy(r["output"], run)
    assert cli_main(["analyze", run, "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for fig in ("fig5_10", "fig5_13", "fig5_14", "fig5_9"):
        assert os.path.getsize(str(tmp_path / f"q_{fig}.png")) > 5000
        assert any(fig in p for p in out["plots"])
    assert out["surface_angles"] == []                   # 0.45 % poured: no 10 % level reached
    assert out["settled_frame_time"] == pytest.approx(0.16)
    d = read_doses(run)
    assert np.allclose(d["doses"], r["dose_mass"], rtol=0, atol=1e-15)
    assert d["interval"].sum() == pytest.approx(sum(r["dose_mass"]), abs=1e-15)
    png = str(tmp_path / "doses.png")
    assert cli_main(["analyze", run, r["output"], "--doses", png, "--json"]) == 0
    assert os.path.getsize(png) > 5000


@pytest.mark.parametrize("screw", [1, 2, 3, 4])
def test_every_screw_builds_walls_the_engine_takes(screw):
    """The presets DosG11-DosG14 (screws 1, 2, 4, 3): the canister's mesh walls pass the engine's checks
    (closed where needed, no edge shared by more than two faces) as the simulation prepares them; the
    cylinder and the cone or core of screws 2 and 3 are one surface (before: two, with end caps meeting
    the sides along one ring, refused as non-manifold)."""
    from taichi_dem.engine.moving_walls import MERGE_TOL
    from taichi_dem.engine.walls.mesh_prep import merge_vertices, prepare_mesh
    from taichi_dem.scenes import canister as C

    v = C.SCENE.resolve("quick", {"screw": screw})
    model = C.build(v, np.random.default_rng(0))
    assert model.meshes
    for m in model.meshes:
        verts, faces = merge_vertices(m.vertices, m.faces, MERGE_TOL)
        prep = prepare_mesh(verts, faces, name=m.name)
        assert prep["n_faces"] > 0


def test_surface_angles_are_read_at_each_poured_level_from_the_nearest_frame(quick, tmp_path):
    """At each poured level the side view of the nearest frame is rendered (walls and coil drawn) and
    its profile fitted over the throat's front half (levels the quick run
    reaches: 0.4 and 0.8 of what it poured). The quick fill is a sparse layer, so its angle is not
    compared here with the beads': tests/test_canister_lateral_view.py does that on a dense bed,
    docs/canister.md on the long runs."""
    import os

    from taichi_dem.app.canister_views import surface_angles
    r = quick[0]
    poured = r["mass_out"] / r["mass_in"]
    levels = (round(0.4 * poured, 5), round(0.8 * poured, 5))
    rows = surface_angles(r["output"], str(tmp_path / "surface"), fractions=levels)
    assert [r["poured_fraction"] for r in rows] == list(levels)
    for r in rows:
        assert os.path.basename(r["image"]) == f"poured_{100 * r['poured_fraction']:g}pc.png"
        assert os.path.getsize(r["image"]) > 5000
        assert abs(r["frame_time"] - r["time"]) <= 0.04 + 1e-9               # the nearest frame (every 0.08 s)
        assert math.isfinite(r["angle_image_deg"]) and math.isfinite(r["angle_positions_deg"])
    assert rows[0]["time"] < rows[1]["time"]


def test_fig5_9_layers_are_those_of_the_settled_fill(quick):
    """The layers of Fig 5.9 come from the frame at the first dose's start (the settle end), not from
    the fill as generated in the air: equal masses, ordered bottom up by the settled heights."""
    from taichi_dem.app.canister_views import settled_layers
    r, left, mass, species, radius = quick
    with h5py.File(r["output"], "r") as f:
        times = f["frames/time"][()]
        generated = f["particles/tag"][()]
    k, tags, z = settled_layers(r["output"])
    assert times[k] == pytest.approx(0.16)                                    # settle_time of the quick preset
    inside = tags >= 0
    n = 6
    assert set(np.unique(tags[inside])) == set(range(n))
    for layer in range(n):
        sel = tags == layer
        assert mass[sel].sum() == pytest.approx(mass[inside].sum() / n, abs=mass.max())
        if layer + 1 < n:
            assert z[sel].max() <= z[tags == layer + 1].min()
    assert np.any(tags[inside] != generated[inside])                          # the fill moved as it settled


@pytest.mark.parametrize("converging", [True, False])
def test_a_canister_deeper_than_its_throat_holds_its_fill(converging, monkeypatch):
    """The real 48 mm depth (Table 5.2): below z_c the side walls converge at 10 degrees to the throat's
    rim, so the quick fill settles with the exit closed and no bead is lost, every one between the
    converging walls. Control: without those walls beads fall through beside the throat."""
    from taichi_dem.engine import Simulation, runtime
    from taichi_dem.scenes import canister as C
    from taichi_dem.scenes import canister_geometry as G

    runtime.ensure(precision="f32")
    if not converging:
        monkeypatch.setattr(G, "_converging", lambda g, h: [])
    v = {p.name: p.default for p in C.PARAMS}
    v.update(C.PRESETS["quick"], depth=0.048)
    sim = Simulation(C.build(v, np.random.default_rng(0)))
    sim.step(int(round(v["settle_time"] / sim.dt)))
    s = sim.read()
    alive, x = s["alive"], s["position"]
    beside = np.abs(x[alive, 1] - 0.024) - G.free_half_depth(C.geometry(v), x[alive, 2])
    if converging:
        assert alive.all()                                    # measured: 520 of 520
        assert beside.max() < 0.0 and x[:, 2].min() > 0.0
    else:
        assert (~alive).sum() > 50                            # measured: 182 of 520 lost


def test_a_deeper_canister_whose_converging_walls_pass_the_lid_is_refused(capsys):
    assert cli_main(["run", "canister", "--preset", "quick", "--set", "depth=0.2", "--set", "side_wall_angle=5",
                     "--out", "/tmp/never.h5"]) == 2
    err = capsys.readouterr().err
    assert "converging walls" in err and len(err.strip().splitlines()) == 1


def test_the_rate_counts_a_poured_bead_only_until_it_left(quick):
    """particle_steps_per_s counts the particle-steps of beads in the run: a bead poured at t_i takes
    t_i / dt steps, not the run's, so the rate of a run whose doses pour beads is
    below n * steps / wall by the poured beads' missing steps."""
    r, left, _, _, _ = quick
    dt = r["sim_time"] / r["steps"]
    gone = np.isfinite(left)
    steps_in = np.where(gone, np.round(left / dt), r["steps"])       # each bead's own count of steps
    assert r["particle_steps_per_s"] * r["wall_time"] == pytest.approx(steps_in.sum(), rel=1e-3)


def test_every_preset_passes_the_scene_checks():
    """Every preset of the canister runs as given: its fill fits the canister (at 0.3 the 548 g of DosG12
    and DosG14 needed 731 cm^3 above the 23 mm canister's throat, which holds 708, and were refused), and
    the checks of `run` pass, before any bead is generated."""
    from taichi_dem.scenes import canister as C

    for name in C.PRESETS:
        v = C.SCENE.resolve(name, {})
        C.check(v)
        vol = v["fill_mass"] / v["density"] / v["fill_packing"]
        assert C._fill_top(v, C.geometry(v), vol) < v["height"]
