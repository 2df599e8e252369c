"""``run --render-every``: taichi_dem.app.render_hook on a RunContext, with the generic
``advance_to`` loop and with a drive that steps the simulation itself and writes frames."""
import os

import numpy as np
import pytest

from taichi_dem.analysis.imagemeta import read_meta

from taichi_dem.engine.model import ContactLaw, Model, Particles, Plane


class _Scene:
    name = "hooktest"
    series = None


def _ctx(tmp_path):
    from taichi_dem.app import Progress, RunContext
    from taichi_dem.engine.simulation import Simulation

    rng = np.random.default_rng(0)
    pos = np.column_stack([np.arange(8) * 0.012, np.zeros(8), 0.01 + 0.02 * rng.random(8)])
    parts = Particles(position=pos, radius=np.full(8, 0.005), half_shaft=0.0, density=1000.0, species=0)
    law = ContactLaw.uniform(1, 0.5, 1e-3, 0.5)
    model = Model(particles=parts, contact=law, dt=1e-4, planes=[Plane((0, 0, 0), (0, 0, 1), False, "floor")],
                  domain=((-0.01, -0.02, -0.01), (0.1, 0.02, 0.05)), container={"box": [-0.006, 0.09, -0.006, 0.006,
                                                                                         0.0, 0.04]})
    sim = Simulation(model)
    return RunContext(_Scene(), {}, sim, None, 0.05, 0.02, 0.02, Progress(0.05, 8, enabled=False))


def test_generic_loop_images_every_interval(ti_f32, tmp_path):
    from taichi_dem.app.render_hook import attach_render_every

    ctx = _ctx(tmp_path)
    d = str(tmp_path / "renders" / "hooktest")
    hook = attach_render_every(ctx, 0.01, d, width=320, height=180, color="speed")
    ctx.advance_to(0.05)
    paths = hook.finish()
    assert [os.path.basename(p) for p in paths] == [f"frame_{k:05d}.png" for k in range(6)]
    metas = [read_meta(p) for p in paths]
    assert np.allclose([m["time"] for m in metas], np.arange(6) * 0.01, atol=1e-9)
    assert len({m["metres_per_pixel"] for m in metas}) == 1           # one framing for the sequence
    assert abs(ctx.sim.time - 0.05) < 1e-9
    # detached: the run goes on past three more render times and writes its own frames, no images
    ctx.advance_to(0.08)
    ctx.write_frame()
    assert abs(ctx.sim.time - 0.08) < 1e-9 and not hook.attached
    pngs = sorted(f for f in os.listdir(d) if f.endswith(".png"))
    assert pngs == [os.path.basename(p) for p in paths] and hook.paths == paths


def test_drive_that_steps_itself_and_default_directory(ti_f32, tmp_path, monkeypatch):
    from taichi_dem.engine.params import ParameterError
    from taichi_dem.app.render_hook import attach_render_every

    monkeypatch.chdir(tmp_path)
    ctx = _ctx(tmp_path)
    with pytest.raises(ParameterError):
        attach_render_every(ctx, 0.0)
    hook = attach_render_every(ctx, 0.004, width=160, height=90)
    for _ in range(5):               # an impact-like drive: steps, then writes a frame
        ctx.sim.step(30)
        ctx.write_frame()
    paths = hook.finish()
    # render times 0, 4, 8, 12 ms are reached by the frames at 3, 6, 9, 12 ms (one image each: the
    # render times stepped over are skipped), then finish() adds the final state at 15 ms
    times = [read_meta(p)["time"] for p in paths]
    assert np.allclose(times, [0.003, 0.006, 0.009, 0.012, 0.015], atol=1e-9)
    assert all(p.startswith(os.path.join("renders", "hooktest")) for p in paths)
    assert os.path.isfile(os.path.join(tmp_path, paths[-1]))


def test_images_survive_their_folder_removed_and_a_failed_write_stops_only_the_images(ti_f32, tmp_path, capsys):
    import shutil

    from taichi_dem.app.render_hook import attach_render_every

    ctx = _ctx(tmp_path)
    d = tmp_path / "renders" / "hooktest"
    hook = attach_render_every(ctx, 0.01, str(d), width=160, height=90)
    ctx.advance_to(0.02)
    shutil.rmtree(d)                 # a user clears renders/ while the run goes on
    ctx.advance_to(0.03)
    assert sorted(os.listdir(d)) == ["frame_00003.png", "frame_00003.png.json"]
    shutil.rmtree(d)
    d.write_text("not a folder")     # nothing can be written there any more
    ctx.advance_to(0.05)
    paths = hook.finish()            # no traceback: the run reaches its end
    assert abs(ctx.sim.time - 0.05) < 1e-9 and len(paths) == 4
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "t = 0.04 s" in err[0] and "goes on without images" in err[0]
