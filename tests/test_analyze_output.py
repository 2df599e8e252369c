"""`taichi-dem analyze` for a reader and a script: a table with units and no JSON unless --json, then
JSON alone; plots with units on the y axis, tick labels that do not run into each other."""
import json
import os
import subprocess
import sys

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from taichi_dem.app.analyze import phase_figure, series_figure  # noqa: E402
from taichi_dem.app.convergence_cli import figure as convergence_figure  # noqa: E402
from taichi_dem.app.plotting import axis_label, unit_of  # noqa: E402


def cli(*args, cwd=None):
    env = dict(os.environ, TAICHI_DEM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "taichi_dem", *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=300)


def overlapping_tick_labels(fig):
    """Pairs of visible, non-empty tick labels on one axis whose boxes intersect (in pixels)."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    bad = []
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            boxes = [(t.get_text(), t.get_window_extent(r)) for t in axis.get_ticklabels(which="both")
                     if t.get_visible() and t.get_text().strip()]
            lo, hi = sorted(axis.get_view_interval())
            for i in range(len(boxes)):
                for j in range(i + 1, len(boxes)):
                    if boxes[i][1].overlaps(boxes[j][1]):
                        bad.append((boxes[i][0], boxes[j][0]))
    return bad


@pytest.fixture(scope="module")
def impact_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("impact")
    p = cli("run", "impact", "--out", str(d / "i.h5"), "--quiet")
    assert p.returncode == 0, p.stderr
    return d / "i.h5"


def test_table_has_units_and_no_json(impact_run):
    p = cli("analyze", str(impact_run), "--no-plots")
    assert p.returncode == 0, p.stderr
    rows = {ln.split()[0]: ln.split()[1:] for ln in p.stdout.splitlines() if ln.strip()}
    assert "{" not in p.stdout                            # no JSON line without --json
    assert rows["sim_time"][-1] == "s" and rows["contact_duration"][-1] == "s"
    assert rows["max_overlap"][-1] == "m" and rows["mass_in"][-1] == "kg"
    assert rows["particle_steps_per_s"][-1] == "1/s" and len(rows["restitution_measured"]) == 1   # a number


def test_json_is_the_whole_stdout(impact_run):
    p = cli("analyze", str(impact_run), "--no-plots", "--json")
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    assert res["scene"] == "impact" and res["restitution_measured"] == pytest.approx(0.6, rel=0.02)


@pytest.mark.parametrize("name, unit", [
    ("kinetic_energy", "J"), ("kinetic_energy_at_0.1s", "J"), ("ek_over_ur", ""), ("U_V", "J"),
    ("bed_top", "m"), ("centre_of_mass_height", "m"), ("mass_inside", "kg"), ("mean_angle", "deg"),
    ("blocking_angle_deg", "deg"), ("rebound_velocity", "m/s"), ("rebound_angular_velocity", "rad/s"),
    ("packing_fraction", ""), ("vsr_window", "s"), ("settling_percent", "%"), ("n_particles", ""),
    ("period", "s"), ("time_to_surface", "s"), ("relative_error", ""), ("contact_duration", "s"),
    ("coil_window_mass", "kg"), ("coil_window_mass_before_dose", "kg"), ("coil_window_mass_final", "kg"),
])
def test_units_from_names(name, unit):
    assert unit_of(name) == unit


def test_series_plot_y_label_has_the_unit():
    fig = series_figure(np.linspace(0, 1, 5), np.ones(5), "kinetic_energy", "bed quick")
    assert fig.axes[0].get_ylabel() == "kinetic energy (J)" == axis_label("kinetic_energy")


def test_phase_diagram_ticks_do_not_overlap():
    from taichi_dem.analysis.energy import phase_diagram_points

    # two seeds of the quick preset: the points lie within a decade (matplotlib then labels minor ticks)
    pts = phase_diagram_points([3.56e-4, 3.9e-4], 0.0081, 0.023, 2500.0, vor=[0.15, 0.16],
                               labels=["quick, 3 g, 0.3 s, seed 0", "quick, 3 g, 0.3 s, seed 1"])
    fig = phase_figure(pts)
    assert overlapping_tick_labels(fig) == []
    assert len([t for t in fig.axes[0].xaxis.get_ticklabels() if t.get_text()]) >= 2   # still labelled


def test_convergence_plot_ticks_do_not_overlap():
    rows = [dict(n=n, precision=p, failed=False, wall_time=w, errors={"restitution": e, "kinetic_energy": e / 3})
            for p, k in (("f64", 1.0), ("f32", 1.1))
            for n, w, e in ((5, 0.8 * k, 0.04), (10, 1.3 * k, 0.021), (20, 2.4 * k, 0.011), (40, 4.6 * k, 0.006))]
    rep = dict(scene="impact", preset="quick", rows=rows,
               reference=dict(n=80, values={"restitution": 0.6, "kinetic_energy": 1e-3}))
    fig = convergence_figure(rep)
    assert overlapping_tick_labels(fig) == []


def test_phase_diagram_labels_name_preset_gamma_and_time():
    """A quick run's point read "quick 0s" (0.25 s rounded to whole seconds, no acceleration)."""
    from taichi_dem.app.analyze import _phase_label

    cfg = {"peak_acceleration": 3.0, "length": 0.023}
    assert _phase_label({"preset": "quick"}, {"sim_time": 0.25}, cfg) == "quick, 3 g, 0.25 s"
    assert _phase_label({"preset": None}, {"sim_time": 1400.0}, dict(cfg, length=0.016)) == "L 16 mm, 3 g, 1400 s"
