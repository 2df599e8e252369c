"""Pictures a reader can use: the time stamp, the scale bar and the colour bar (or legend) of a render,
and framing on the material rather than on the container. Checked on the pixels: the bar is as long as
its stated length over the image's metres per pixel (from the PNG's own metadata), the colour bar holds
the particles' colormap from 0 at its bottom to the fastest speed at its top, the annotations lie in
bands no particle reaches, and framing on the material makes the material fill the image."""
import json

import h5py
import numpy as np
import pytest

from taichi_dem.analysis.imagemeta import read_meta, world_to_pixel

BG = np.array((255, 255, 255), np.uint8)
WALL = np.array((70, 70, 70), np.uint8)
BOX = [0.0, 0.06, -0.01, 0.01, 0.0, 0.15]          # a tall container, the material in its bottom fifth
W, H = 480, 360


def _heap():
    """12 spheres of 4 mm radius in two rows on the floor, speeds 0, 0.1, ..., 1.1 m/s."""
    x = 0.006 + 0.0095 * np.arange(6)
    pos = np.array([[xi, 0.0, z] for z in (0.004, 0.012) for xi in x])
    vel = np.zeros((12, 3))
    vel[:, 0] = 0.1 * np.arange(12)
    return pos, vel


def write_run(path, n_frames=2):
    pos, vel = _heap()
    n = len(pos)
    with h5py.File(path, "w") as f:
        f.attrs.update(format="taichi-dem/1", scene="hand_made", preset="test",
                       config=json.dumps({"container": {"box": BOX}}))
        p = f.create_group("particles")
        p["species"] = np.array([0, 1] * 6)
        p["radius"] = np.full(n, 0.004)
        p["half_shaft"] = np.zeros(n)
        p["mass"] = np.ones(n)
        p["tag"] = np.zeros(n, int)
        fr = f.create_group("frames")
        fr["time"] = 0.125 * np.arange(n_frames)
        fr["position"] = np.stack([pos] * n_frames)
        fr["orientation"] = np.tile([1.0, 0, 0, 0], (n_frames, n, 1))
        fr["velocity"] = np.stack([vel] * n_frames)
        fr["alive"] = np.ones((n_frames, n), bool)
        fr["container_offset"] = np.zeros((n_frames, 3))
    return pos, vel


@pytest.fixture
def run(ti_f32, tmp_path):
    path = str(tmp_path / "heap.h5")
    write_run(path)
    return path


def material_mask(img):
    return np.any(img != BG, axis=2) & np.any(img != WALL, axis=2)


def bbox(mask):
    v, u = np.nonzero(mask)
    return u.min(), v.min(), u.max(), v.max()


def test_default_render_is_unchanged(run):
    """No option: the image of the renderer called as before, bit for bit, and no annotation recorded."""
    from taichi_dem.render import render_run
    from taichi_dem.render.renderer import render_frame
    from taichi_dem.render.colors import colors_for

    img, meta = render_run(run, color="speed", width=W, height=H)
    pos, vel = _heap()
    ref, _ = render_frame(pos, np.tile([1.0, 0, 0, 0], (12, 1)), np.full(12, 0.004), np.zeros(12),
                          colors_for("speed", speed=vel), width=W, height=H, container={"box": BOX})
    assert np.array_equal(img, ref)
    assert "annotations" not in meta and meta["framing"] == "container"


def test_scale_bar_is_its_stated_length(run, tmp_path):
    from taichi_dem.render import render_run
    from taichi_dem.render.annotate import INK_BGR

    png = str(tmp_path / "bar.png")
    img, _ = render_run(run, width=W, height=H, out_png=png, scale_bar=True)
    meta = read_meta(png)                                   # what a reader of the file gets
    bar = meta["annotations"]["scale_bar"]
    s = meta["metres_per_pixel"]
    mant = bar["length_m"] / 10 ** np.floor(np.log10(bar["length_m"]))
    assert min(abs(mant - m) for m in (1, 2, 5)) < 1e-9       # a round length
    ink = np.all(img == np.array(INK_BGR, np.uint8), axis=2)
    # the longest horizontal run of the bar's colour in the image, measured on the pixels
    best = 0
    for row in ink:
        d = np.diff(np.concatenate([[0], row.astype(int), [0]]))
        if (d == 1).any():
            best = max(best, int((np.flatnonzero(d == -1) - np.flatnonzero(d == 1)).max()))
    assert abs(best - bar["length_m"] / s) <= 1.0, (best, bar["length_m"] / s)
    assert 0.08 * W <= best <= 0.2 * W + 1
    assert bar["label"] == f"{bar['length_m'] * 1e3:g} mm"


def test_color_bar_holds_the_speed_colormap(run):
    """Speed colouring: a bar of the same viridis map, 0 at its bottom row, the fastest particle's
    speed (1.1 m/s) at its top; the species colouring gets a legend of its two colours instead."""
    from taichi_dem.render import render_run
    from taichi_dem.render.colors import colormap, palette

    img, meta = render_run(run, color="speed", width=W, height=H, color_bar=True)
    cb = meta["annotations"]["color_bar"]
    assert cb["vmin"] == 0.0 and cb["vmax"] == pytest.approx(1.1) and cb["unit"] == "m/s"
    u0, v0, u1, v1 = cb["px"]
    assert v1 - v0 > 0.4 * H and u0 > 0.8 * W                 # a tall strip at the right
    col = img[v0:v1 + 1, (u0 + u1) // 2].astype(int)
    want = colormap(np.linspace(1.1, 0.0, v1 - v0 + 1), 0.0, 1.1).astype(int)
    assert np.abs(col - want).max() <= 1
    assert np.all(np.diff(col[:, 1]) <= 0)                   # viridis' green falls from top to bottom
    plain, _ = render_run(run, color="speed", width=W, height=H)
    assert np.all(plain[v0:v1 + 1, u0:u1 + 1] == BG)          # the strip is the bar's, not the scene's

    img, meta = render_run(run, color="species", width=W, height=H, color_bar=True)
    leg = meta["annotations"]["legend"]
    assert leg["labels"] == ["0", "1"]
    for c in palette([0, 1], "species"):
        assert np.all(img == c, axis=2).sum() >= 64          # a swatch of each species colour


def test_time_stamp_and_bands_free_of_material(run):
    from taichi_dem.render import render_run
    from taichi_dem.render.annotate import reserve
    from taichi_dem.render.framing import to_camera_pixels

    img, meta = render_run(run, frame=1, width=W, height=H, time_stamp=True, scale_bar=True, color_bar=True,
                           framing="material")
    ts = meta["annotations"]["time_stamp"]
    assert ts["label"] == "t = 0.125 s" and ts["time"] == 0.125
    u0, v0, u1, v1 = ts["px"]
    assert (img[v0:v1 + 1, u0:u1 + 1].min(axis=2) < 100).sum() >= 20      # dark text there
    right, bottom = reserve(W, H, True, True, True)
    pos, _ = _heap()
    cam = to_camera_pixels(pos, meta)
    r = 0.004 / meta["metres_per_pixel"]
    assert (cam[:, 0] + r).max() < W - right and (cam[:, 1] + r).max() < H - bottom
    band = np.zeros((H, W), bool)
    band[H - bottom:] = True
    band[:, W - right:] = True
    for a, b, c, d in meta["annotations_px"]:
        band[b:d + 1, a:c + 1] = False
    assert np.all(img[band] == BG)                            # the bands hold only the annotations


def test_framing_on_the_material_fills_the_image(run):
    from taichi_dem.render import render_run

    whole, m_whole = render_run(run, width=W, height=H)
    mat, m_mat = render_run(run, width=W, height=H, framing="material")
    assert m_mat["framing"] == "material" and m_mat["metres_per_pixel"] < 0.5 * m_whole["metres_per_pixel"]
    a0, b0, a1, b1 = bbox(material_mask(whole))
    c0, d0, c1, d1 = bbox(material_mask(mat))
    area_whole = (a1 - a0 + 1) * (b1 - b0 + 1) / (W * H)
    area_mat = (c1 - c0 + 1) * (d1 - d0 + 1) / (W * H)
    assert area_mat > 3 * area_whole
    assert max((c1 - c0 + 1) / W, (d1 - d0 + 1) / H) > 0.8  # fills the binding side, up to the margins
    pos, _ = _heap()
    for x, _, z in pos:                                       # still where the metadata says
        u, v = np.rint(world_to_pixel(m_mat, x, z)).astype(int)
        assert material_mask(mat)[v, u]


def test_cli_options_render_and_run_image(run, tmp_path):
    from taichi_dem.app.cli import main
    from taichi_dem.app.commands import cli_render

    png = str(tmp_path / "a.png")
    assert cli_render([run, "--out", png, "--width", "320", "--height", "240", "--framing", "material",
                       "--color", "speed", "--annotate"]) == 0
    meta = read_meta(png)
    assert meta["framing"] == "material" and set(meta["annotations"]) == {"scale_bar", "time_stamp", "color_bar"}
    assert cli_render([run, "--out", png, "--framing", "heap"]) == 2
    img = str(tmp_path / "impact.png")
    assert main(["run", "impact", "--out", str(tmp_path / "i.h5"), "--quiet", "--image", img,
                 "--framing", "material", "--scale-bar"]) == 0
    meta = read_meta(img)
    assert meta["framing"] == "material" and set(meta["annotations"]) == {"scale_bar"}


def test_the_analyses_paint_the_annotations_over(run, tmp_path):
    """analysis.walls.remove_walls (what profile and rod-angle call first) leaves nothing of the
    annotations for a segmentation to take as material; the profile of an annotated render still finds
    the heap's top (16 mm) and width (55.5 mm)."""
    from taichi_dem.analysis.imagemeta import read_meta
    from taichi_dem.analysis.profile import profile_image
    from taichi_dem.analysis.walls import remove_walls
    from taichi_dem.render import render_run

    png = str(tmp_path / "a.png")
    img, _ = render_run(run, width=W, height=H, out_png=png, time_stamp=True, scale_bar=True, color_bar=True)
    meta = read_meta(png)
    clean, _ = remove_walls(img, meta)
    for u0, v0, u1, v1 in meta["annotations_px"]:
        assert np.any(img[v0:v1 + 1, u0:u1 + 1] != BG)
        assert np.all(clean[v0:v1 + 1, u0:u1 + 1] == BG)
    res = profile_image(png)
    s = res["metres_per_pixel"]
    assert np.nanmax(res["z"]) == pytest.approx(0.016, abs=2 * s)
    # the width of the material (55.5 mm) to 2 px a side: each flank's last, partly covered column
    # may count, and the heap stands 4 px from the box's side walls, whose lines are painted over
    width = np.isfinite(res["z"]).sum() * s
    assert width == pytest.approx(0.0555, abs=4 * s)
    # and the annotations change nothing: the plain render of the same frame gives the same width
    render_run(run, width=W, height=H, out_png=str(tmp_path / "p.png"))
    plain = profile_image(str(tmp_path / "p.png"))
    assert width == pytest.approx(np.isfinite(plain["z"]).sum() * plain["metres_per_pixel"], abs=1.5 * s)
