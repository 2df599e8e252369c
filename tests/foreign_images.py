"""Test images from renderers other than taichi-dem's, with their truth from the scene that made them.

* :func:`povray_heap` -- POV-Ray 3.7 (``povray``, Debian package ``povray``): a heap of beads filling a
  cone of known angle (:func:`analysis.synthetic.packed_cone`) in four colours by height, on a wooden
  floor slab, before a grey textured (granite) wall, lit by an area light from the upper left front
  (soft shadows of the beads on the wall) that fades with distance (a light gradient), orthographic
  side view, JPEG. Truth: the cone's angle and the exact side silhouette of the spheres.
* :func:`matplotlib_rods` -- matplotlib (Agg): rods (lines of width D with round caps) of known angles
  in several colours on a light textured background with a gradient, some pairs side by side or
  crossing, then blur, noise and JPEG (OpenCV).

``python -m tests.foreign_images`` rewrites the committed POV-Ray images in tests/images/.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import tempfile

import numpy as np

HERE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "images")
POVRAY_CASES = {"povray_heap_30": dict(angle_deg=30.0, seed=1), "povray_heap_22": dict(angle_deg=22.0, seed=2)}
_COLOURS = [(0.75, 0.15, 0.12), (0.15, 0.55, 0.2), (0.2, 0.3, 0.75), (0.85, 0.7, 0.15)]  # r, g, b by height


def silhouette(pos, rad, x):
    """Top of the spheres seen from the side (along y) at abscissae x: max_i z_i + sqrt(r_i^2 - dx^2)."""
    dx = x[:, None] - pos[None, :, 0]
    h = rad[None, :] ** 2 - dx ** 2
    top = np.where(h >= 0, pos[None, :, 2] + np.sqrt(np.maximum(h, 0)), -np.inf)
    return top.max(axis=1)


def povray_scene(angle_deg, seed, width, height, base_radius=0.015, radius=0.00045):
    """(POV-Ray scene text, truth dict) of a bead heap; world x right, y away, z up (metres)."""
    from taichi_dem.analysis.synthetic import packed_cone
    pos, rad = packed_cone(angle_deg=angle_deg, base_radius=base_radius, radius=radius, jitter=0.3, seed=seed)
    span_x = 2.6 * base_radius
    s = span_x / width
    zc = 0.25 * height * s  # image centre height: the slab top 25 % of the height below it
    hz = pos[:, 2] / max(pos[:, 2].max(), 1e-9)
    lines = ["#version 3.7;", "global_settings { assumed_gamma 1.0 }",
             f"camera {{ orthographic location <0, {zc}, -0.2> look_at <0, {zc}, 0> "
             f"right <{span_x}, 0, 0> up <0, {height * s}, 0> }}",
             "light_source { <-0.04, 0.002, -0.06> color rgb 1.5 area_light <0.008,0,0>, <0,0.008,0>, 5, 5 "
             "adaptive 1 jitter fade_distance 0.06 fade_power 1 }",  # low at the left: shadows up and right
             "light_source { <0.02, 0.08, -0.2> color rgb 0.35 shadowless }",
             f"plane {{ z, {base_radius + 0.002} pigment {{ granite scale 0.004 color_map {{ [0 rgb 0.52] "
             "[0.5 rgb 0.6] [1 rgb 0.68] } } finish { diffuse 0.9 ambient 0.05 } }",
             f"box {{ <-0.05, -0.02, -{base_radius + 0.002}>, <0.05, 0, {base_radius + 0.002}> pigment "
             "{ wood turbulence 0.1 scale 0.01 color_map { [0 rgb <0.55,0.36,0.2>] [1 rgb <0.42,0.26,0.14>] } } "
             "finish { diffuse 0.8 ambient 0.05 } }"]
    for p, r, t in zip(pos, rad, hz):
        c = _COLOURS[min(int(t * 4), 3)]
        lines.append(f"sphere {{ <{p[0]:.6f}, {p[2]:.6f}, {p[1]:.6f}>, {r:.6f} pigment {{ rgb <{c[0]}, {c[1]}, {c[2]}> }} "
                     "finish { phong 0.4 diffuse 0.8 ambient 0.05 } }")
    x = -0.5 * span_x + (np.arange(width) + 0.5) * s
    z = np.maximum(silhouette(pos, rad, x), 0.0)  # beyond the heap: the slab's top, z = 0
    truth = {"cone_angle_deg": angle_deg, "metres_per_pixel": s, "left_m": -0.5 * span_x,
             "top_m": zc + 0.5 * height * s, "width_m": span_x, "n_beads": int(len(pos)),
             "silhouette_z": z.tolist()}
    return "\n".join(lines) + "\n", truth


def povray_heap(angle_deg, seed, out_jpg, width=640, height=400, quality=75, antialias=True):
    """Render the heap with POV-Ray to ``out_jpg`` (JPEG at ``quality``); returns the truth dict
    (written beside it as ``out_jpg + '.truth.json'``). Needs ``povray`` on PATH."""
    import cv2
    text, truth = povray_scene(angle_deg, seed, width, height)
    with tempfile.TemporaryDirectory() as d:
        pov, png = os.path.join(d, "heap.pov"), os.path.join(d, "heap.png")
        with open(pov, "w") as f:
            f.write(text)
        cmd = ["povray", f"+I{pov}", f"+O{png}", f"+W{width}", f"+H{height}", "-D", "+FN", "+WT1"]
        cmd += ["+A0.2", "+R2"] if antialias else ["-A"]
        subprocess.run(cmd, check=True, capture_output=True, cwd=d)
        img = cv2.imread(png, cv2.IMREAD_COLOR)
    ok, buf = cv2.imencode(".jpg", img, [int(cv2.IMWRITE_JPEG_QUALITY), int(quality)])
    assert ok
    with open(out_jpg, "wb") as f:
        f.write(buf.tobytes())
    truth.update(renderer="POV-Ray 3.7", jpeg_quality=quality, width=width, height=height)
    with open(out_jpg + ".truth.json", "w") as f:
        json.dump(truth, f)
    return truth


def have_povray() -> bool:
    return shutil.which("povray") is not None


def matplotlib_rods(seed=0, n_single=36, n_side=3, n_cross=3, width=800, height=600, d_px=12.0, aspect=4.0,
                    quality=70):
    """(BGR image, truth dict) of rods drawn by matplotlib; truth: ``angles_deg`` (with the horizontal)."""
    import cv2
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rng = np.random.default_rng(seed)
    L = aspect * d_px
    rods = []  # (u, v, orientation rad from +x towards image up)

    def free(u, v, extra=1.4):
        return all(math.hypot(u - a, v - b) > extra * L for a, b, _ in rods)

    tries = 0
    while len(rods) < n_single and tries < 20000:
        tries += 1
        u, v = rng.uniform(L, width - L), rng.uniform(L, height - L)
        if free(u, v, 1.1):
            rods.append((u, v, rng.uniform(0, math.pi)))
    pairs = 0
    while pairs < n_side + n_cross and tries < 40000:
        tries += 1
        u, v = rng.uniform(1.5 * L, width - 1.5 * L), rng.uniform(1.5 * L, height - 1.5 * L)
        if not free(u, v, 1.6):
            continue
        t = rng.uniform(0, math.pi)
        if pairs < n_side:  # side by side, touching along their length
            nx, ny = -math.sin(t), -math.cos(t)  # image normal (v down)
            rods += [(u, v, t), (u + d_px * nx, v + d_px * ny, t + rng.uniform(-0.05, 0.05))]
        else:  # crossing at 40-90 degrees
            rods += [(u, v, t), (u, v, t + rng.uniform(0.7, 1.57))]
        pairs += 1
    dpi = 100
    fig = plt.figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.axis("off")
    yy, xx = np.mgrid[0:height, 0:width]
    tex = 0.86 + 0.05 * np.sin(xx / 23.0) * np.cos(yy / 17.0) + 0.08 * (xx / width) - 0.04 * (yy / height)
    ax.imshow(np.dstack([tex * 0.97, tex, tex * 0.93]).clip(0, 1), extent=(0, width, height, 0), interpolation="bilinear")
    cols = ["#1f4e9a", "#a8322d", "#2f7d3a", "#6b4a9b"]
    lw = d_px * 72.0 / dpi
    for k, (u, v, t) in enumerate(rods):
        h = 0.5 * (L - d_px)
        du, dv = h * math.cos(t), -h * math.sin(t)
        ax.plot([u - du, u + du], [v - dv, v + dv], color=cols[k % len(cols)], lw=lw, solid_capstyle="round")
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[:, :, :3][:, :, ::-1].copy()
    plt.close(fig)
    img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 0.8)
    img = np.clip(img + rng.normal(0, 4.0, img.shape), 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", img, [int(cv2.IMWRITE_JPEG_QUALITY), int(quality)])
    img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    ang = np.array([min(math.degrees(t) % 180, 180 - math.degrees(t) % 180) for _, _, t in rods])
    return img, {"angles_deg": ang, "n": len(rods), "diameter_px": d_px, "aspect": aspect}


if __name__ == "__main__":  # pragma: no cover - regenerates the committed images
    for name, kw in POVRAY_CASES.items():
        t = povray_heap(out_jpg=os.path.join(HERE, name + ".jpg"), **kw)
        print(name, t["n_beads"], "beads")
