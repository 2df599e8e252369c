"""Renderer: exact silhouettes, scale metadata, depth order, determinism, run files and the CLI.

Reference values are geometric: a sphere of radius r seen at s metres per pixel covers
pi r^2 / s^2 pixel centres (the count of lattice points in a disc of radius R = 50 px differs
from pi R^2 by O(R^(2/3)), well under 1 %); a spherocylinder's orthographic silhouette is the
set of pixel centres within r of its projected shaft.
"""
import json
import math

import h5py
import numpy as np
import pytest

from taichi_dem.analysis.imagemeta import read_meta, world_to_pixel

W, H = 400, 300
BOUNDS = [-0.02, 0.06, -0.03, 0.03, 0.0, 0.06]        # 0.08 x 0.06 m: s = 2e-4 m/px in side view
BG = (255, 255, 255)


def quat_axis_angle(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def mask_of(img, bg=BG):
    return np.any(img != np.array(bg, np.uint8), axis=2)


@pytest.fixture
def render(ti_f32):
    from taichi_dem.render.renderer import render_frame
    return render_frame


@pytest.mark.parametrize("view", ["side", "front", "top"])
def test_sphere_disc_area_and_place(render, view):
    r, centre = 0.01, np.array([0.021, 0.004, 0.033])
    img, meta = render([centre], None, [r], [0.0], view=view, width=W, height=H, bounds=BOUNDS)
    s = meta["metres_per_pixel"]
    assert meta["view"] == view and img.shape == (H, W, 3) and img.dtype == np.uint8
    m = mask_of(img)
    assert abs(m.sum() - math.pi * r * r / s ** 2) < 0.02 * math.pi * r * r / s ** 2
    ax = {"x": 0, "y": 1, "z": 2}
    u0, v0 = world_to_pixel(meta, centre[ax[meta["axes"][0]]], centre[ax[meta["axes"][1]]])
    vv, uu = np.nonzero(m)
    assert abs(uu.mean() - u0) < 0.1 and abs(vv.mean() - v0) < 0.1
    # shaded like a bead: lit from the upper left, darker at the lower right
    up_left = img[int(v0 - 0.4 * r / s), int(u0 - 0.4 * r / s)].astype(int).sum()
    low_right = img[int(v0 + 0.6 * r / s), int(u0 + 0.6 * r / s)].astype(int).sum()
    assert up_left > low_right + 100


def _capsule_mask(meta, a_px, b_px, r_px):
    vv, uu = np.mgrid[0:H, 0:W].astype(float)
    d = b_px - a_px
    t = np.clip(((uu - a_px[0]) * d[0] + (vv - a_px[1]) * d[1]) / max(d @ d, 1e-12), 0, 1)
    return np.hypot(uu - a_px[0] - t * d[0], vv - a_px[1] - t * d[1]) <= r_px


@pytest.mark.parametrize("tilt_deg", [0.0, 30.0, 75.0])
def test_rod_silhouette(render, tilt_deg):
    # shaft in the x-z plane at tilt_deg above the horizontal: rotate body z about +y by 90 - tilt
    r, half = 0.004, 0.009
    centre = np.array([0.02, 0.0, 0.03])
    q = quat_axis_angle([0, 1, 0], math.radians(90.0 - tilt_deg))
    img, meta = render([centre], [q], [r], [half], view="side", width=W, height=H, bounds=BOUNDS)
    s = meta["metres_per_pixel"]
    m = mask_of(img)
    axis = np.array([math.cos(math.radians(tilt_deg)), 0.0, math.sin(math.radians(tilt_deg))])
    ends = [centre + half * axis, centre - half * axis]
    a_px, b_px = (np.array(world_to_pixel(meta, e[0], e[2])) for e in ends)
    expected = _capsule_mask(meta, a_px, b_px, r / s)
    assert np.count_nonzero(m != expected) <= 4          # boundary pixels at rounding distance only
    # length and width along and across the image direction of the shaft
    vv, uu = np.nonzero(m)
    along = np.array([axis[0], -axis[2]])
    across = np.array([axis[2], axis[0]])
    pts = np.column_stack([uu, vv])
    length = np.ptp(pts @ along)
    width = np.ptp(pts @ across)
    assert abs(length - 2 * (half + r) / s) <= 1.0 + 1e-9
    assert abs(width - 2 * r / s) <= 1.0 + 1e-9


def test_rod_end_on_is_a_disc(render):
    r, half = 0.005, 0.02
    img, meta = render([[0.02, 0.0, 0.03]], [quat_axis_angle([1, 0, 0], math.pi / 2)], [r], [half],
                       view="side", width=W, height=H, bounds=BOUNDS)
    area = mask_of(img).sum()
    expected = math.pi * (r / meta["metres_per_pixel"]) ** 2
    assert abs(area - expected) < 0.03 * expected


@pytest.mark.parametrize("view", ["side", "front", "top"])
def test_depth_order(ti_f32, view):
    from taichi_dem.render.renderer import get_renderer
    from taichi_dem.render.framing import VIEWS

    d = np.array(VIEWS[view]["d"])
    h = np.array(VIEWS[view]["h"])
    base = np.array([0.02, 0.0, 0.03])
    near = base - 0.015 * d                     # towards the camera
    far = base + 0.015 * d + 0.008 * h          # behind, shifted sideways so part of it shows
    rod_q = quat_axis_angle(np.cross([0, 0, 1.0], h) if view != "top" else [0, 1, 0], math.pi / 2)
    renderer = get_renderer(W, H)
    for order in ([0, 1], [1, 0]):              # the result does not depend on the particle order
        pos = np.array([near, far])[order]
        quats = np.array([[1.0, 0, 0, 0], rod_q])[order]     # far one is a rod along h
        radius = np.array([0.008, 0.006])[order]
        half = np.array([0.0, 0.01])[order]
        img, meta = renderer.render(pos, quats, radius, half, view=view, bounds=BOUNDS)
        ids = renderer.particle_ids()
        ax = {"x": 0, "y": 1, "z": 2}
        pix = [np.rint(world_to_pixel(meta, p[ax[meta["axes"][0]]], p[ax[meta["axes"][1]]])).astype(int)
               for p in (near, far)]
        near_id, far_id = order.index(0), order.index(1)
        assert ids[pix[0][1], pix[0][0]] == near_id       # the near sphere hides the rod's middle
        tip = far + 0.014 * h                               # the rod's far tip sticks out
        u, v = np.rint(world_to_pixel(meta, tip[ax[meta["axes"][0]]], tip[ax[meta["axes"][1]]])).astype(int)
        assert ids[v, u] == far_id
        assert (ids >= 0).sum() == mask_of(img).sum()


def test_deterministic_bytes(ti_f32):
    from taichi_dem.render import Renderer, colors_for, render_frame

    rng = np.random.default_rng(3)
    n = 3000
    pos = rng.uniform([0, -0.02, 0], [0.04, 0.02, 0.05], (n, 3))
    q = rng.normal(size=(n, 4))
    radius = rng.uniform(0.001, 0.002, n)
    half = np.where(rng.random(n) < 0.5, 0.002, 0.0)
    col = colors_for("species", species=rng.integers(0, 3, n))
    box = {"box": [0, 0.04, -0.02, 0.02, 0, 0.05]}
    a, meta_a = render_frame(pos, q, radius, half, col, width=W, height=H, container=box)
    b, meta_b = render_frame(pos, q, radius, half, col, width=W, height=H, container=box)
    c, _ = Renderer(W, H).render(pos, q, radius, half, col, container=box)
    assert a.tobytes() == b.tobytes() == c.tobytes() and meta_a == meta_b
    assert len(np.unique(a.reshape(-1, 3), axis=0)) > 100        # shaded, not flat


def test_container_outline_and_alive(render):
    box = [0.0, 0.04, -0.01, 0.01, 0.0, 0.05]
    img, meta = render([[0.02, 0.0, 0.01], [0.02, 0.0, 0.04]], None, [0.005, 0.005], None,
                       width=W, height=H, container={"box": box}, alive=[True, False])
    u_left, v_mid = np.rint(world_to_pixel(meta, box[0], 0.03)).astype(int)
    assert tuple(img[v_mid, u_left]) == (70, 70, 70)
    assert tuple(img[v_mid, u_left + 3]) == BG
    u, v = np.rint(world_to_pixel(meta, 0.02, 0.04)).astype(int)   # the dead particle is not drawn
    assert tuple(img[v, u]) == BG
    u, v = np.rint(world_to_pixel(meta, 0.02, 0.01)).astype(int)
    assert tuple(img[v, u]) != BG
    # the default framing holds the whole container
    assert meta["left_m"] <= box[0] and meta["top_m"] >= box[5]


def test_colors_for():
    from taichi_dem.render import colors_for

    sp = colors_for("species", species=np.array([0, 1, 0, 11]))
    assert sp.shape == (4, 3) and sp.dtype == np.uint8
    assert (sp[0] == sp[2]).all() and not (sp[0] == sp[1]).all() and (sp[3] == sp[1]).all()
    tg = colors_for("tag", tag=np.array([0, 1, 2, 3]))
    assert len({tuple(c) for c in tg}) == 4
    v = np.array([[0, 0, 0], [0, 0, 1.0], [0, 3.0, 4.0]])
    spd = colors_for("speed", speed=v)
    assert tuple(spd[0]) == (84, 1, 68) and tuple(spd[2]) == (37, 231, 253)   # viridis ends, BGR
    own = np.array([[1, 2, 3]], np.uint8)
    assert (colors_for("values", values=own) == own).all()
    with pytest.raises(ValueError):
        colors_for("species")
    with pytest.raises(ValueError):
        colors_for("rainbow", species=[0])


def _write_run(path, container):
    n, frames = 3, 2
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "taichi-dem/1"
        f.attrs["scene"] = "hand_made"
        f.attrs["preset"] = "test"
        f.attrs["config"] = json.dumps({"container": container})
        p = f.create_group("particles")
        p["species"] = np.array([0, 1, 1])
        p["radius"] = np.array([0.005, 0.004, 0.003])
        p["half_shaft"] = np.array([0.0, 0.008, 0.0])
        p["mass"] = np.ones(n)
        p["tag"] = np.array([0, 1, 2])
        fr = f.create_group("frames")
        fr["time"] = np.array([0.0, 0.1])
        pos = np.array([[0.01, 0.0, 0.01], [0.03, 0.0, 0.02], [0.05, 0.0, 0.03]])
        fr["position"] = np.stack([pos, pos + [0, 0, 0.005]])
        q = np.tile([1.0, 0, 0, 0], (frames, n, 1))
        q[:, 1] = quat_axis_angle([0, 1, 0], math.pi / 2)          # the rod lies along x
        fr["orientation"] = q
        fr["velocity"] = np.tile([0.0, 0, 0.2], (frames, n, 1))
        fr["angular_velocity"] = np.zeros((frames, n, 3))
        fr["alive"] = np.array([[True, True, True], [True, True, False]])
        fr["container_offset"] = np.array([[0, 0, 0], [0, 0, 0.002]])


def test_render_run_and_cli(ti_f32, tmp_path, capsys):
    from taichi_dem.app.commands import cli_render
    from taichi_dem.render import render_run

    box = [0.0, 0.06, -0.01, 0.01, 0.0, 0.05]
    run = str(tmp_path / "run.h5")
    _write_run(run, {"box": box})
    out = str(tmp_path / "img" / "last.png")
    img, meta = render_run(run, frame=-1, view="side", color="species", out_png=out, width=320, height=240)
    assert meta["frame"] == 1 and meta["time"] == pytest.approx(0.1)
    stored = read_meta(out)
    for key in ("view", "axes", "metres_per_pixel", "left_m", "top_m", "background_bgr"):
        assert stored[key] == meta[key]
    assert stored["width"] == 320 and stored["format"] == "taichi-dem-image/1"
    # particles where frame 1 puts them; the dead third one absent; the box moved up by 2 mm
    for x, z, drawn in ((0.01, 0.015, True), (0.03, 0.025, True), (0.05, 0.035, False)):
        u, v = np.rint(world_to_pixel(meta, x, z)).astype(int)
        assert (tuple(img[v, u]) != BG) == drawn
    u, v = np.rint(world_to_pixel(meta, 0.022, 0.025)).astype(int)     # inside the horizontal rod
    assert tuple(img[v, u]) != BG
    u, v = np.rint(world_to_pixel(meta, 0.02, box[5] + 0.002)).astype(int)
    assert tuple(img[v, u]) == (70, 70, 70)

    png = str(tmp_path / "cli.png")
    assert cli_render([run, "--frame", "0", "--view", "top", "--color", "speed", "--width", "160",
                       "--height", "120", "--out", png]) == 0
    assert read_meta(png)["view"] == "top" and read_meta(png)["frame"] == 0
    capsys.readouterr()
    assert cli_render([str(tmp_path / "missing.h5"), "--out", png]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "missing.h5" in err
    assert cli_render([run, "--frame", "7", "--out", png, "--overwrite"]) == 2   # an existing --out: refused first
    assert "frame 7" in capsys.readouterr().err


def test_image_sequence_writer(ti_f32, tmp_path):
    from taichi_dem.render import ImageSequenceWriter

    w = ImageSequenceWriter(str(tmp_path / "seq"), prefix="bed", color="tag", width=W, height=H,
                            container={"box": [0.0, 0.04, -0.01, 0.01, 0.0, 0.05]})
    for k in range(2):
        path = w.write(0.01 * k, [[0.02, 0.0, 0.01 + 0.01 * k]], None, [0.005], [0.0], tag=[1],
                       velocity=[[0, 0, 1.0]])
        assert path.endswith(f"bed_{k:05d}.png")
    m0, m1 = (read_meta(p) for p in w.paths)
    assert m0["metres_per_pixel"] == m1["metres_per_pixel"] and m0["left_m"] == m1["left_m"]
    assert m1["time"] == pytest.approx(0.01)


def test_view_without_display(tmp_path, monkeypatch, capsys):
    from taichi_dem.app.commands import cli_view
    from taichi_dem.render.viewer import NEEDS, sphere_chain

    run = str(tmp_path / "run.h5")
    _write_run(run, {"box": [0, 0.06, -0.01, 0.01, 0, 0.05]})
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert cli_view([run]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(NEEDS) and "DISPLAY" in err[0]
    assert cli_view([str(tmp_path / "missing.h5")]) == 2
    # rods become chains of spheres over the shaft, spheres stay single
    c, r, owner = sphere_chain([[0, 0, 0], [1, 0, 0]], [[1, 0, 0, 0], [1, 0, 0, 0]], [0.01, 0.01],
                               [0.0, 0.02])
    assert (owner == 0).sum() == 1 and (owner == 1).sum() == 9
    assert np.allclose(c[owner == 1][[0, -1]], [[1, 0, -0.02], [1, 0, 0.02]])


def test_same_image_under_f64_runtime(taichi_opts):
    from taichi_dem.engine import runtime
    from taichi_dem.render.renderer import render_frame

    args = ([[0.02, 0.0, 0.03], [0.03, 0.01, 0.03]], [[1, 0, 0, 0], [0.8, 0.6, 0, 0]], [0.008, 0.005],
            [0.0, 0.01])
    images = []
    for precision in ("f64", "f32"):
        runtime.ensure(precision=precision, **taichi_opts)
        images.append(render_frame(*args, width=W, height=H, bounds=BOUNDS)[0])
    assert np.count_nonzero(np.any(images[0] != images[1], axis=2)) <= 3
