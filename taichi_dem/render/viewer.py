"""Replaying a run file in an interactive Taichi GGUI window (``taichi-dem view RUN.h5``).

Controls: drag with the left mouse button to orbit, ``=``/``-`` (or up/down arrows) to zoom,
left/right arrows to orbit by keys, space to pause, ``n`` to step one frame while paused,
``c`` to cycle the colour mode (species, tag, speed), escape to quit.

GGUI draws spheres only, so a spherocylinder is shown as a chain of spheres along its shaft
(:func:`sphere_chain`), spaced at most half a radius apart. Where there is no display
(neither ``DISPLAY`` nor ``WAYLAND_DISPLAY``) or no Vulkan, the command prints one line and
exits with code 2; :mod:`taichi_dem.render.renderer` makes images without a display.
"""
from __future__ import annotations

import math
import os
import socket

import numpy as np

from .framing import shaft_axes

NEEDS = "taichi-dem view needs a display with Vulkan; none found here"
COLOR_CYCLE = ("species", "tag", "speed")


def _answers(family, address, timeout: float = 1.0) -> bool:
    """Whether a socket server accepts a connection at ``address``."""
    s = socket.socket(family, socket.SOCK_STREAM)
    s.settimeout(timeout)
    try:
        s.connect(address)
        return True
    except OSError:
        return False
    finally:
        s.close()


def _x_server_answers(display: str) -> bool:
    """Whether the X server named by ``DISPLAY`` (``[host]:n[.screen]``) accepts a connection: its
    Unix socket /tmp/.X11-unix/Xn (also the abstract one) for a local display, TCP port 6000 + n else."""
    host, sep, rest = display.rpartition(":")
    num = rest.split(".")[0]
    if not sep or not num.isdigit():
        return False
    if host in ("", "unix") or host.startswith("/"):
        path = host if host.startswith("/") else f"/tmp/.X11-unix/X{num}"
        return any(_answers(socket.AF_UNIX, a) for a in (path, "\0" + path))
    return _answers(socket.AF_INET, (host, 6000 + int(num)))


def _wayland_answers(env) -> bool:
    name = env["WAYLAND_DISPLAY"]
    path = name if name.startswith("/") else os.path.join(env.get("XDG_RUNTIME_DIR", ""), name)
    return _answers(socket.AF_UNIX, path)


def display_problem(environ=None) -> str | None:
    """Why no window can open here (a short reason), or None when a display answers: ``DISPLAY`` or
    ``WAYLAND_DISPLAY`` must be set and its server accept a connection (GLFW otherwise ends the
    process with "cannot initialize GLFW", exit 1)."""
    env = os.environ if environ is None else environ
    if not env.get("DISPLAY") and not env.get("WAYLAND_DISPLAY"):
        return "neither DISPLAY nor WAYLAND_DISPLAY is set"
    if env.get("WAYLAND_DISPLAY") and _wayland_answers(env):
        return None
    if env.get("DISPLAY") and _x_server_answers(env["DISPLAY"]):
        return None
    names = " nor ".join(f"{k}={env[k]}" for k in ("DISPLAY", "WAYLAND_DISPLAY") if env.get(k))
    return f"no display server answers at {names}"


def sphere_chain(positions, orientations, radius, half_shaft, alive=None):
    """Spheres that draw each particle: (centres (M, 3) m, radii (M,) m, owner (M,) particle index).

    A sphere is itself; a spherocylinder is ``ceil(2 half_shaft / (radius / 2)) + 1`` spheres of
    its radius evenly spaced over its shaft, so the chain's outline deviates from the true
    surface by less than 4 % of the radius.
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    n = len(positions)
    radius = np.broadcast_to(np.asarray(radius, dtype=float), (n,))
    half_shaft = np.zeros(n) if half_shaft is None else np.broadcast_to(np.asarray(half_shaft, float), (n,))
    idx = np.arange(n) if alive is None else np.flatnonzero(np.asarray(alive, dtype=bool))
    axes = shaft_axes(orientations, n)[idx]
    count = np.where(half_shaft[idx] > 0,
                     np.ceil(2 * half_shaft[idx] / np.maximum(0.5 * radius[idx], 1e-12)).astype(np.int64) + 1, 1)
    owner = np.repeat(idx, count)
    start = np.repeat(np.cumsum(count) - count, count)
    k = np.arange(len(owner)) - start
    c = np.repeat(count, count)
    frac = np.where(c > 1, k / np.maximum(c - 1, 1) * 2.0 - 1.0, 0.0)
    centres = positions[owner] + (frac * half_shaft[owner])[:, None] * np.repeat(axes, count, axis=0)
    return centres, radius[owner].copy(), owner


def open_window(title: str, width: int = 1280, height: int = 720, arch: str = "cpu"):
    """A GGUI window (initialises Taichi on ``arch``, f32). Raises whatever GGUI raises without Vulkan."""
    import taichi as ti

    from ..engine import runtime

    runtime.ensure(arch=arch, precision="f32")
    return ti.ui.Window(title, (width, height), vsync=True)


def replay(window, run: str, color: str = "species", fps: float = 30.0) -> int:  # pragma: no cover - needs a display
    """Replay run file ``run`` in ``window`` until it is closed; ``fps``: run frames per second."""
    import time

    import taichi as ti

    from ..io import open_run
    from .frames import particle_colors, read_run_frame

    with open_run(run) as f:
        n_frames = f["frames"]["position"].shape[0]
    first = read_run_frame(run, 0)
    _, _, owner0 = sphere_chain(first["position"], first["orientation"], first["radius"], first["half_shaft"])
    cap = max(1, len(owner0))
    centres_f = ti.Vector.field(3, ti.f32, shape=cap)
    radii_f = ti.field(ti.f32, shape=cap)
    colors_f = ti.Vector.field(3, ti.f32, shape=cap)
    lo, hi = first["position"].min(axis=0), first["position"].max(axis=0)
    target = 0.5 * (lo + hi)
    distance = 2.0 * max(float(np.max(hi - lo)), 1e-3)
    azimuth, elevation = -math.pi / 2, 0.3
    canvas, scene, gui = window.get_canvas(), window.get_scene(), window.get_gui()
    camera = ti.ui.Camera()
    frame, paused, mode = 0, False, COLOR_CYCLE.index(color)
    last_mouse, last_advance = None, time.perf_counter()

    def load(k):
        fr = read_run_frame(run, k)
        c, r, own = sphere_chain(fr["position"], fr["orientation"], fr["radius"], fr["half_shaft"], fr["alive"])
        col = particle_colors(COLOR_CYCLE[mode], fr["species"], fr["tag"], fr["velocity"], len(fr["radius"]))
        m = min(len(own), cap)
        buf_c = np.zeros((cap, 3), np.float32)
        buf_r = np.zeros(cap, np.float32)
        buf_k = np.zeros((cap, 3), np.float32)
        buf_c[:m], buf_r[:m] = c[:m], r[:m]
        buf_k[:m] = col[own[:m]][:, ::-1] / 255.0
        centres_f.from_numpy(buf_c)
        radii_f.from_numpy(buf_r)
        colors_f.from_numpy(buf_k)
        return m, fr["time"]

    count, t_sim = load(frame)
    while window.running:
        for e in window.get_events(ti.ui.PRESS):
            if e.key == ti.ui.ESCAPE:
                window.running = False
            elif e.key == ti.ui.SPACE:
                paused = not paused
            elif e.key == "n":
                frame = (frame + 1) % n_frames
                count, t_sim = load(frame)
            elif e.key == "c":
                mode = (mode + 1) % len(COLOR_CYCLE)
                count, t_sim = load(frame)
            elif e.key in ("=", "+", ti.ui.UP):
                distance *= 0.9
            elif e.key in ("-", ti.ui.DOWN):
                distance /= 0.9
            elif e.key == ti.ui.LEFT:
                azimuth -= 0.1
            elif e.key == ti.ui.RIGHT:
                azimuth += 0.1
        mouse = window.get_cursor_pos()
        if window.is_pressed(ti.ui.LMB) and last_mouse is not None:
            azimuth -= 4.0 * (mouse[0] - last_mouse[0])
            elevation = min(1.5, max(-1.5, elevation - 4.0 * (mouse[1] - last_mouse[1])))
        last_mouse = mouse
        now = time.perf_counter()
        if not paused and now - last_advance >= 1.0 / fps and n_frames > 1:
            frame = (frame + 1) % n_frames
            count, t_sim = load(frame)
            last_advance = now
        eye = target + distance * np.array([math.cos(elevation) * math.cos(azimuth),
                                            math.cos(elevation) * math.sin(azimuth), math.sin(elevation)])
        camera.position(*eye)
        camera.lookat(*target)
        camera.up(0.0, 0.0, 1.0)
        scene.set_camera(camera)
        scene.ambient_light((0.3, 0.3, 0.3))
        scene.point_light(pos=tuple(eye + [0.0, 0.0, distance]), color=(0.8, 0.8, 0.8))
        scene.particles(centres_f, radius=0.0, per_vertex_color=colors_f, per_vertex_radius=radii_f,
                        index_count=count)
        canvas.set_background_color((1.0, 1.0, 1.0))
        canvas.scene(scene)
        with gui.sub_window("run", 0.01, 0.01, 0.32, 0.12):
            gui.text(f"frame {frame}/{n_frames - 1}  t = {t_sim:.4f} s  colour {COLOR_CYCLE[mode]}")
            gui.text("drag: orbit  =/-: zoom  space: pause  n: step  c: colour")
        window.show()
    return 0
