"""The ``angle_of_repose`` scene (thesis §5.4) on its quick preset: the heap angle measured from
rendered side views of the heap agrees within 1.5 degrees with the same flank fit on the side
views' top edges computed from the particle positions, and within 4 degrees with the
surface-bead fit of analysis.heap.heap_angle_from_positions (a different estimator: mean surface
against radius instead of the silhouette's upper envelope against height); the angle is a
plausible angle of repose of frictional spheres without rolling resistance (mu = 0.5)."""
import numpy as np
import pytest

from taichi_dem import scenes
from taichi_dem.engine.params import ParameterError
from taichi_dem.app.runner import run_scene


def test_quick_heap_angle_image_vs_positions(ti_f32):
    r = run_scene("angle_of_repose", "quick", progress=False)
    a_img, a_sil, a_pos = (r["angle_from_image_deg"], r["angle_from_positions_silhouette_deg"],
                           r["angle_from_positions_deg"])
    assert abs(a_img - a_sil) <= 1.5                         # measured: 0.003 deg
    assert abs(a_img - a_pos) <= 4.0                         # measured: 2.9 deg (0.4-3 over seeds)
    assert 15.0 <= a_img <= 45.0 and 15.0 <= a_sil <= 45.0   # measured: 19.4 deg
    assert 12.0 <= a_pos <= 45.0                             # measured: 16.5 deg
    # the procedure ran: a base layer held under the rim, beads fell past it, a heap stands above it
    assert r["n_base_layer"] > 100 and r["n_removed"] > 100 and r["n_heap"] > 300
    assert r["heap_height"] > 3 * 2 * 0.375e-3                 # measured: 2.8 mm, 3.8 small-bead diameters
    assert abs(r["sim_time"] - 0.4) < 1e-6                   # both steps, reported through the runner
    # the steps of both Simulations (the ring raised, then lowered): 0.4 s at the model's dt
    v = scenes.get("angle_of_repose").resolve("quick", {})
    dt = scenes.get("angle_of_repose").build(v, np.random.default_rng(0)).dt
    assert r["steps"] == round(0.4 / dt)                      # measured before the fix: 3000 of 4000


def test_parameter_errors_are_one_line():
    sc = scenes.get("angle_of_repose")
    for bad in (dict(rim_height=0.0002), dict(fill_height=0.0001), dict(base_radius=0.0006)):
        with pytest.raises(ParameterError) as e:
            sc.build(sc.resolve("quick", bad), np.random.default_rng(0))
        assert "\n" not in str(e.value)
