"""The vibrated-container scenes of thesis chapters 2-4 (issue 3): every named preset builds a valid Model
(no Taichi), the thesis geometry comes out right, and each ``quick`` preset runs through ``run_scene``
to a physically sensible outcome."""
import math

import numpy as np
import pytest

from taichi_dem import scenes
from taichi_dem.analysis.rods import mean_angle_with_horizontal, rod_axis_from_quaternion
from taichi_dem.analysis.segregation import vsr
from taichi_dem.scenes import cereal_box, cereal_convection, rods_box, rods_periodic, shape_segregation
from taichi_dem.app.cli import main as cli_main
from taichi_dem.app.runner import run_scene

THESIS_SCENES = ("cereal_box", "cereal_convection", "rods_box", "rods_periodic", "shape_segregation")

NAMED = {
    "cereal_box": [f"SS{k}" for k in (12, 14, 15, 16, 17, 18, 19, 20, 21, 22, 24, 25, 26, 27)],
    "cereal_convection": [f"Conv{k}" for k in (9, 13, 14, 15, 16, 17, 18, 19)],
    "rods_box": ["Sim1", "Sim2", "Sim3", "Exp1", "Exp2", "Exp3"],
    "rods_periodic": ["Sim4_1g", "Sim4_1.2g", "Sim4_1.5g", "Sim4_2g", "Sim4_3g", "Sim4_4g", "Sim4_6g", "Sim5_3g",
                      "Sim6_1.5g", "Sim6_3g", "Sim6_4g", "Sim7_3g", "Sim8_3g", "Sim9_3g", "Sim10_3g", "Sim11_2g",
                      "Sim11_3g", "Sim11_4g", "Sim11_6g"],
    "shape_segregation": [f"IsoSim{k}" for k in range(4, 11)] + [f"SHS{k}" for k in range(1, 14)],
}


_FILLS = {}


@pytest.fixture
def cached_fills(monkeypatch):
    """The cereal presets differ only in their contact laws: reuse the (slow, pure-Python) random fill of
    a geometry already built with the same seed (same arguments give the same result)."""
    from taichi_dem.scenes import containers

    def fill(lx, ly, radii, packing, rng, *a, **kw):
        key = (lx, ly, packing, tuple(np.asarray(r).tobytes() for r in radii), a, tuple(sorted(kw.items())))
        if key not in _FILLS:
            _FILLS[key] = containers.fill_spheres_in_slabs(lx, ly, radii, packing, rng, *a, **kw)
        return _FILLS[key]

    monkeypatch.setattr(cereal_box, "fill_spheres_in_slabs", fill)
    monkeypatch.setattr(cereal_convection, "fill_spheres_in_slabs", fill)


def _analyze(path, capsys, *extra):
    """``taichi-dem analyze`` on a run file: exit 0 and its JSON line."""
    capsys.readouterr()
    assert cli_main(["analyze", str(path), "--json", "--no-plots", *extra]) == 0
    import json
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def _quick(scene, tmp_path, capsys, keys):
    """Run the quick preset into a file; ``taichi-dem analyze`` opens it and finds the run's metrics
    ``keys`` and its frames. (analyze reads the metrics the run stored: comparing their values with the
    run's would compare a number with itself. Each test recomputes its physics from the file instead.)"""
    path = tmp_path / f"{scene}.h5"
    r = run_scene(scene, "quick", progress=False, out=str(path))
    m = _analyze(path, capsys)
    assert set(keys) <= set(m) and m["frames"] >= 2
    return r


def _build(scene, preset, seed=0):
    sc = scenes.get(scene)
    v = sc.resolve(preset)
    model = sc.build(v, np.random.default_rng(seed))
    model.validate()
    return v, model


def test_scenes_registered_with_quick_and_thesis_presets():
    assert set(THESIS_SCENES) <= set(scenes.names())
    for name in THESIS_SCENES:
        presets = scenes.get(name).presets
        assert "quick" in presets
        assert set(NAMED[name]) <= set(presets), name


@pytest.mark.parametrize("scene,preset", [(s, p) for s in THESIS_SCENES for p in NAMED[s] + ["quick"]])
def test_every_preset_builds_a_valid_model(scene, preset, cached_fills):
    v, model = _build(scene, preset)
    assert model.dt <= model.stability_limit()
    assert scenes.get(scene).duration(v) > v["settle_time"]
    p = model.particles
    assert np.all(np.isfinite(p.position)) and p.n > 0


def test_thesis_values_in_presets():
    v = scenes.get("cereal_box").resolve("SS18")
    assert (v["friction"], v["wall_friction"], v["restitution"]) == (0.15, 0.15, 0.6)
    assert scenes.get("cereal_box").resolve("SS24")["restitution"] == 0.01
    assert scenes.get("cereal_convection").resolve("Conv15")["friction"] == 0.75
    assert scenes.get("cereal_convection").resolve("Conv15")["wall_friction"] == 0.15
    assert scenes.get("rods_box").resolve("Sim3")["friction"] == 0.75
    assert scenes.get("rods_box").resolve("Exp2")["peak_acceleration"] == 2.0
    for name, L in (("Sim4_3g", 0.023), ("Sim8_3g", 0.0129), ("Sim11_6g", 0.0115)):
        v = scenes.get("rods_periodic").resolve(name)
        assert v["length"] == L
        # §3.4: 0.768 m for Sim. 4, "reduced proportionally to the reduction in particle length"
        assert rods_periodic.period(v) == pytest.approx(0.768 * L / 0.023)
    assert rods_periodic.period(scenes.get("rods_periodic").resolve("Sim4_3g")) == pytest.approx(0.768)
    assert rods_periodic.tip_gap(scenes.get("rods_periodic").resolve("Sim4_3g")) == pytest.approx(0.001)
    assert scenes.get("shape_segregation").resolve("IsoSim9")["restitution"] == 0.6   # rho 450: cereal-like
    v = scenes.get("shape_segregation").resolve("SHS2")
    assert (v["frequency"], v["density"], v["restitution"], v["friction"], v["contact_time"]) == \
        (25.0, 2500.0, 0.95, 0.95, 2e-5)
    # A = Gamma g / (2 pi f)^2 = 1.99 mm at 25 Hz, Gamma 5
    assert 5.0 * 9.81 / (2 * math.pi * 25.0) ** 2 == pytest.approx(1.99e-3, abs=0.01e-3)


def test_cereal_box_composition():
    v, model = _build("cereal_box", "SS18")
    p = model.particles
    n_big, n_mini = int(np.sum(p.species == 0)), int(np.sum(p.species == 1))
    assert abs(n_big - 710) <= 2 and abs(n_mini - 2818) <= 2
    m = p.mass
    assert m.sum() == pytest.approx(0.38, rel=0.01)
    assert m[p.species == 1].sum() / m.sum() == pytest.approx(0.5, abs=0.01)
    # four fill layers, each holding a quarter of each species, stacked bottom to top
    for k in range(4):
        sel = p.tag == k
        assert abs(np.sum(sel & (p.species == 0)) - n_big / 4) <= 1
    assert np.all(np.diff([p.position[p.tag == k, 2].mean() for k in range(4)]) > 0)


def test_iso_volume_geometry():
    sph = math.pi * 0.0065 ** 3 / 6
    for name in shape_segregation.TABLE_4_1:
        v = scenes.get("shape_segregation").resolve(name)
        vol = shape_segregation.particle_volume(v["long_diameter"], v["long_length"])
        assert vol == pytest.approx(sph, rel=0.01), name
        assert (v["n_long"], v["n_short"], v["density"], v["frequency"]) == (135, 135, 450.0, 50.0)
    sph6 = math.pi * 0.006 ** 3 / 6
    for name in ("SHS1", "SHS2", "SHS3", "SHS10", "SHS11", "SHS12", "SHS13"):
        v = scenes.get("shape_segregation").resolve(name)
        for which in ("long", "short"):
            assert shape_segregation.particle_volume(v[f"{which}_diameter"], v[f"{which}_length"]) == \
                pytest.approx(sph6, rel=0.01), (name, which)


def test_shape_segregation_starts_homogeneous_in_height():
    """§4.3 starts from a homogeneous mixture: generated in slabs, the two species' centres of mass start at
    the same height to ~1 % (VSR within 0.03 of 1 over 8 seeds), against the few percent by which one random
    fill of the whole region sets them apart (the IsoSim10 runs before the slabs started at VSR 1.057)."""
    sc = scenes.get("shape_segregation")

    def initial_vsr(layers, seed):
        v = sc.resolve("IsoSim10", {"fill_layers": layers})
        p = sc.build(v, np.random.default_rng(seed)).particles
        return vsr(p.position[:, 2], p.species == 0)          # species 0: the rods

    v = sc.resolve("IsoSim10")
    assert shape_segregation.fill_layer_count(v, 0.13) == 9          # slabs >= 2 x the 7.1 mm rods
    slabs = np.array([initial_vsr(0, s) for s in range(8)])
    single = np.array([initial_vsr(1, s) for s in range(8)])
    assert np.all(np.abs(slabs - 1) < 0.03), slabs
    assert np.std(slabs) < np.std(single) / 3, (slabs, single)
    p = sc.build(v, np.random.default_rng(0)).particles
    z = p.position[:, 2]
    edges = np.linspace(z.min(), z.max() + 1e-9, 10)   # 9 bands: even shares (one fill: 7-12 apart)
    for lo, hi in zip(edges[:-1], edges[1:]):
        band = (z >= lo) & (z < hi)
        assert abs(np.sum(band & (p.species == 0)) - np.sum(band & (p.species == 1))) <= 2


def test_rod_initial_states():
    _, m = _build("rods_box", "Exp3")
    ang = mean_angle_with_horizontal(rod_axis_from_quaternion(m.particles.orientation))
    assert ang > 89.0 and m.particles.n == 64
    assert np.sum(m.particles.position[:, 2] > 2 * 0.023) == 20      # the third layer is not full
    _, m = _build("rods_box", "Sim2")
    assert mean_angle_with_horizontal(rod_axis_from_quaternion(m.particles.orientation)) < 1e-6
    _, m = _build("rods_box", "Sim1")
    ax = rod_axis_from_quaternion(m.particles.orientation)
    assert np.allclose(ax[:, 1], 0.0) and 30.0 < mean_angle_with_horizontal(ax) < 60.0
    v, m = _build("rods_periodic", "Sim4_3g")
    x = m.particles.position[:, 0]
    assert m.particles.n == 256 and m.periodic[0] == pytest.approx(0.768)
    assert x.min() > 0 and x.max() < 0.768
    # the seeded perturbation is small against the rotation barrier U_R
    ke = 0.5 * m.particles.mass * np.sum(m.particles.velocity ** 2, axis=1)
    u_r = rods_periodic._barriers(v)["U_R"]
    assert ke.max() < 0.1 * u_r


# --------------------------------------------------------------------------- quick runs (Taichi)

def test_cereal_box_quick(ti_f32, tmp_path, capsys):
    v, model = _build("cereal_box", "quick")
    r = _quick("cereal_box", tmp_path, capsys, ("mini_fraction", "bed_height", "settling_percent"))
    fill_top = float(np.max(model.particles.position[:, 2] + model.particles.radius))
    f0 = np.array(r["initial_mini_fraction"])
    f1 = np.array(r["mini_fraction"])
    # layers of equal mass: their mean Mini fraction is the filled 50 %, and every layer starts mixed
    assert f0.mean() == pytest.approx(0.5, abs=0.02) and f1.mean() == pytest.approx(0.5, abs=0.02)
    assert np.all((f0 > 0.3) & (f0 < 0.7)) and np.all((f1 >= 0) & (f1 <= 1))
    # the poured bed settled far below the loose fill, at a random-packing solid fraction
    h0 = r["initial_bed_height"]
    assert h0 < 0.6 * fill_top
    packing = np.sum(4 / 3 * np.pi * model.particles.radius ** 3) / (v["box_x"] * v["box_y"] * h0)
    assert 0.45 < packing < 0.68
    assert 0.9 < r["settling_percent"] / 100 < 1.2


def test_cereal_convection_quick(ti_f32, tmp_path, capsys):
    r = _quick("cereal_convection", tmp_path, capsys, ("time_to_surface", "short_walls_vz", "centre_vz"))
    assert 0.05 < r["n_particles_tracer"] / r["n_particles"] < 0.25
    assert 0.02 < r["bed_height"] < 0.1
    for k in ("large_walls_vz", "short_walls_vz", "centre_vz"):
        assert np.isfinite(r[k]) and abs(r[k]) < 0.1          # a slow drift, not the vibration (0.25 m/s)
    assert r["large_wall_direction"] in ("UW", "DW", "-")
    # a mid-height tracer in a 4-cm bed cannot surface within 0.2 s of shaking
    assert math.isnan(r["time_to_surface"]) and r["time_to_surface_lower_bound"] == pytest.approx(0.2)


def _final_angles(path):
    """Angle with the horizontal (deg) of every rod in the run file's last frame, from its quaternion
    by R(q) e_z written out here (not the package's helper), and the rods' mass (kg)."""
    import h5py

    with h5py.File(path, "r") as f:
        w, x, y, z = np.asarray(f["frames/orientation"][-1], float).T
        mass = f["particles/mass"][()]
    axis_z = 1 - 2 * (x * x + y * y)
    return np.degrees(np.arcsin(np.clip(np.abs(axis_z), 0, 1))), mass


def test_rods_box_quick(ti_f32, tmp_path, capsys):
    r = _quick("rods_box", tmp_path, capsys, ("mean_angle", "bottom_layers_mean_angle"))
    assert r["initial_mean_angle"] < 2.0 and r["initial_bottom_layers_mean_angle"] < 2.0
    ang, _ = _final_angles(tmp_path / "rods_box.h5")      # the observable is the final state's mean angle
    assert r["mean_angle"] == pytest.approx(ang.mean(), abs=1e-3)
    assert r["mean_angle"] > r["initial_mean_angle"] + 2.0   # 3 g shakes the top of the lattice loose
    assert r["fluctuant_energy"] > 0
    assert 0.02 < r["centre_of_mass_height"] < 0.2


def test_rods_periodic_planar_perturbation_stays_planar(ti_f32):
    """Symmetry: a lattice perturbed only in the x-z plane feels no force across the box, so the run stays
    exactly planar (the default); a 3-D perturbation lets rods move and tilt across the box, never further
    than the walls allow (clearance (box_y - D) / 2 = 0.45 mm, plus a contact overlap)."""
    from taichi_dem.engine.simulation import Simulation
    sc = scenes.get("rods_periodic")
    out = {}
    for planar in (1, 0):
        v = sc.resolve("quick", {"perturb_planar": planar, "settle_time": 0.01})
        sim = Simulation(sc.build(v, np.random.default_rng(3)))
        sim.step(int(round(0.03 / sim.dt)))               # 0.01 s at rest, then 0.02 s at 3 g
        s = sim.read()
        out[planar] = (s, v)
    s, v = out[1]
    y = s["position"][:, 1]
    assert np.all(s["velocity"][:, 1] == 0.0) and np.all(y == y[0]) and y[0] == pytest.approx(v["box_y"] / 2)
    assert np.all(rod_axis_from_quaternion(s["orientation"])[:, 1] == 0.0)
    s, v = out[0]
    dy = np.abs(s["position"][:, 1] - v["box_y"] / 2)
    tilt = np.abs(rod_axis_from_quaternion(s["orientation"])[:, 1])
    assert dy.max() > 1e-5 and tilt.max() > 1e-4                # the rods left the plane
    clearance = (v["box_y"] - v["diameter"]) / 2
    assert dy.max() < clearance + 1e-4                          # walls hold them (overlap << 0.1 mm)


def test_rods_periodic_quick(ti_f32, tmp_path, capsys):
    r = _quick("rods_periodic", tmp_path, capsys, ("vor", "peak_fluctuant_energy", "regime"))
    v = scenes.get("rods_periodic").resolve("quick")
    assert r["initial_bottom_layers_mean_angle"] < 2.0
    ang, mass = _final_angles(tmp_path / "rods_periodic.h5")
    assert r["mean_angle"] == pytest.approx(ang.mean(), abs=1e-3)
    assert r["vor"] == pytest.approx(r["bottom_layers_mean_angle"] / v["vor_max_angle"], rel=1e-12)
    # eq 3.3-3.4 with the rod's mass as the engine integrated it (eq 1.10) and the preset's D and L
    m, g, D, L = float(mass[0]), 9.81, v["diameter"], v["length"]
    assert r["U_H"] == pytest.approx(m * g * D, rel=1e-6) and r["U_V"] == pytest.approx(m * g * L, rel=1e-6)
    assert r["U_R"] == pytest.approx(m * g * (L / 2 - D / 2), rel=1e-6)
    assert r["ek_over_ur"] == pytest.approx(r["peak_fluctuant_energy"] / (m * g * (L / 2 - D / 2)), rel=1e-6)
    # §3.7's rule: random past U_V, vertical past U_R, else horizontal
    x, y = r["ek_over_ur"], r["ek_over_uv"]
    assert r["regime"] == ("random" if y >= 1 else "vertical" if x >= 1 else "horizontal")
    assert r["peak_fluctuant_energy"] > 0
    assert r["period"] == pytest.approx(0.192)
    # the phase diagram of Fig 3.13 from the run file: the run's point, E_K over the barriers of eq 3.3-3.4
    pytest.importorskip("matplotlib")
    png = tmp_path / "phase.png"
    pd = _analyze(tmp_path / "rods_periodic.h5", capsys, "--phase-diagram", str(png))
    (pt,) = pd["points"]
    assert pt["ek_over_ur"] == pytest.approx(r["ek_over_ur"]) and pt["ek_over_uv"] == pytest.approx(r["ek_over_uv"])
    assert pt["regime"] == r["regime"] and png.stat().st_size > 1000


def test_shape_segregation_quick(ti_f32, tmp_path, capsys):
    r = _quick("shape_segregation", tmp_path, capsys, ("vsr", "vsr_mean", "top_half_long_fraction"))
    assert np.isfinite(r["vsr"]) and 0.5 < r["vsr"] < 2.0
    assert np.isfinite(r["initial_vsr"]) and 0.7 < r["initial_vsr"] < 1.4   # poured mixed
    assert np.isfinite(r["vsr_mean"]) and r["vsr_window"] == pytest.approx([0.05, 0.15], abs=2e-3)
    # the final state's observables recomputed here from the run file's last frame, written out (eq 4.1
    # with equal masses within a species, the bed's top as the mean top of its highest 5 %, the top half
    # cut at half that height, Fig 4.7), not with the package's helpers
    import h5py
    with h5py.File(tmp_path / "shape_segregation.h5", "r") as f:
        z = f["frames/position"][-1][:, 2] - f["frames/container_offset"][-1][2]
        species, radius = f["particles/species"][()], f["particles/radius"][()]
    long_ = species == 0
    assert r["vsr"] == pytest.approx(z[long_].mean() / z[~long_].mean(), rel=1e-5)
    tops = np.sort(z + radius)[::-1]
    height = tops[:max(1, round(0.05 * len(z)))].mean()
    assert r["bed_height"] == pytest.approx(height, rel=1e-5) and 0.01 < height < 0.05
    upper = z > height / 2
    assert r["top_half_long_fraction"] == pytest.approx(long_[upper].mean(), abs=1e-12)
    ang, _ = _final_angles(tmp_path / "shape_segregation.h5")
    assert r["mean_angle_long"] == pytest.approx(ang[long_].mean(), abs=1e-3) and "mean_angle_short" not in r
    ref = r["vsr_mean"]                                   # §4.4's rule: segregated below 0.9 or above 1.1
    assert r["segregation"] == ("long_bottom" if ref < 0.9 else "long_top" if ref > 1.1 else "mixed")
