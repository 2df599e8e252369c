"""A run in an interactive Taichi GGUI window: a run file replayed (``taichi-dem view RUN.h5``) or a
simulation drawn as it steps (``taichi-dem view --live SCENE``, the source in :mod:`taichi_dem.app.live`).

Controls: drag with the left mouse button to orbit, ``=``/``-`` (or up/down arrows) to zoom,
left/right arrows to orbit by keys, space to pause, ``n`` to step once while paused (a frame; live:
one drawing interval), ``c`` to cycle the colour mode (species, tag, speed), ``p`` to save a
screenshot (``view-NAME-K.png`` and a ``.json`` beside it with the camera's view and projection
matrices), ``w`` to write (live: a frame and a checkpoint into the run file), escape to quit.
The container's walls are drawn as lines, the outline the offscreen renderer draws
(:func:`taichi_dem.render.framing.container_segments`), moving with the container.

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

from .framing import container_segments, shaft_axes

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
    """A GGUI window (initialises Taichi on ``arch``, f32, unless it runs). Raises whatever GGUI raises
    without Vulkan."""
    import taichi as ti

    from ..engine import runtime

    if runtime.current() is None or runtime.current()["arch"] != arch:
        runtime.ensure(arch=arch, precision="f32")
    return ti.ui.Window(title, (width, height), vsync=False, fps_limit=60)


class RunFrames:
    """The frames of a run file, as the window's source: :meth:`frame`, :meth:`advance`, :meth:`write`."""

    def __init__(self, path: str):
        from ..io import open_run

        with open_run(path) as f:
            self.n_frames = int(f["frames"]["position"].shape[0])
        if self.n_frames == 0:
            raise ValueError(f"{path} holds no frames")
        self.path, self.k = path, 0
        self.name = os.path.splitext(os.path.basename(path))[0]

    def frame(self) -> dict:
        from .frames import read_run_frame

        return read_run_frame(self.path, self.k)

    def advance(self):
        self.k = (self.k + 1) % self.n_frames

    def label(self) -> str:
        return f"frame {self.k}/{self.n_frames - 1}"

    def write(self) -> str:
        return "a replay writes nothing (w writes in --live mode)"

    def close(self):
        pass


class _Buffers:
    """Taichi fields the window draws from, grown when a frame needs more."""

    def __init__(self):
        self.cap, self.wall_cap = 0, 0

    def spheres(self, centres, radii, colors):
        import taichi as ti

        m = len(radii)
        if m > self.cap:
            self.cap = max(m, 2 * self.cap, 1)
            self.c = ti.Vector.field(3, ti.f32, shape=self.cap)
            self.r = ti.field(ti.f32, shape=self.cap)
            self.k = ti.Vector.field(3, ti.f32, shape=self.cap)
        pad = self.cap - m
        self.c.from_numpy(np.pad(np.asarray(centres, np.float32).reshape(-1, 3), ((0, pad), (0, 0))))
        self.r.from_numpy(np.pad(np.asarray(radii, np.float32), (0, pad)))
        self.k.from_numpy(np.pad(np.asarray(colors, np.float32).reshape(-1, 3), ((0, pad), (0, 0))))
        return m

    def walls(self, segments):
        import taichi as ti

        v = np.asarray(segments, np.float32).reshape(-1, 3)
        if len(v) > self.wall_cap:
            self.wall_cap = max(len(v), 2 * self.wall_cap)
            self.w = ti.Vector.field(3, ti.f32, shape=self.wall_cap)
        if len(v):
            self.w.from_numpy(np.pad(v, ((0, self.wall_cap - len(v)), (0, 0))))
        return len(v)


def run_window(window, source, color: str = "species", fps: float = 30.0, paused: bool = False,
               shots: str = ".") -> int:  # pragma: no cover - needs a display (tests/test_viewer_window.py)
    """Draw ``source`` (a :class:`RunFrames`, or the live simulation of :mod:`taichi_dem.app.live`) in
    ``window`` until it is closed; ``fps``: advances per second at most. Returns 0."""
    import json
    import time

    import taichi as ti

    from .frames import particle_colors

    buf = _Buffers()
    mode = COLOR_CYCLE.index(color)
    canvas, scene, gui = window.get_canvas(), window.get_scene(), window.get_gui()
    camera = ti.ui.Camera()
    width, height = window.get_window_shape()
    state = {}

    def load():
        fr = source.frame()
        c, r, own = sphere_chain(fr["position"], fr["orientation"], fr["radius"], fr["half_shaft"], fr["alive"])
        col = particle_colors(COLOR_CYCLE[mode], fr["species"], fr["tag"], fr["velocity"], len(fr["radius"]))
        state.update(count=buf.spheres(c, r, col[own][:, ::-1] / 255.0),
                     lines=buf.walls(container_segments(fr.get("container"), None)), time=fr["time"])
        return fr

    first = load()
    x = first["position"][first["alive"]] if first["alive"].any() else first["position"]
    segs = container_segments(first.get("container"), None).reshape(-1, 3)
    pts = np.concatenate([x, segs]) if len(segs) else x
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    target = 0.5 * (lo + hi)
    distance = 2.0 * max(float(np.max(hi - lo)), 1e-3)
    azimuth, elevation = -math.pi / 2, 0.3
    last_mouse, last_advance, shot, message = None, time.perf_counter(), 0, ""
    while window.running:
        for e in window.get_events(ti.ui.PRESS):
            if e.key == ti.ui.ESCAPE:
                window.running = False
            elif e.key == ti.ui.SPACE:
                paused = not paused
            elif e.key == "n":
                source.advance()
                load()
            elif e.key == "c":
                mode = (mode + 1) % len(COLOR_CYCLE)
                load()
            elif e.key == "w":
                message = source.write()
            elif e.key == "p":
                state["shoot"] = True
            elif e.key in ("=", "+", ti.ui.UP):
                distance *= 0.9
            elif e.key in ("-", ti.ui.DOWN):
                distance /= 0.9
            elif e.key == ti.ui.LEFT:
                azimuth -= 0.1
            elif e.key == ti.ui.RIGHT:
                azimuth += 0.1
        if not window.running:
            break
        mouse = window.get_cursor_pos()
        if window.is_pressed(ti.ui.LMB) and last_mouse is not None:
            azimuth -= 4.0 * (mouse[0] - last_mouse[0])
            elevation = min(1.5, max(-1.5, elevation - 4.0 * (mouse[1] - last_mouse[1])))
        last_mouse = mouse
        now = time.perf_counter()
        if not paused and now - last_advance >= 1.0 / fps:
            source.advance()
            load()
            last_advance = now
        eye = target + distance * np.array([math.cos(elevation) * math.cos(azimuth),
                                            math.cos(elevation) * math.sin(azimuth), math.sin(elevation)])
        camera.position(*eye)
        camera.lookat(*target)
        camera.up(0.0, 0.0, 1.0)
        camera.z_near(0.01 * distance)       # GGUI's default 0.1 m would clip a centimetre scene
        camera.z_far(100.0 * distance)
        scene.set_camera(camera)
        scene.ambient_light((0.3, 0.3, 0.3))
        scene.point_light(pos=tuple(eye + [0.0, 0.0, distance]), color=(0.8, 0.8, 0.8))
        if state["count"]:
            scene.particles(buf.c, radius=0.0, per_vertex_color=buf.k, per_vertex_radius=buf.r,
                            index_count=state["count"])
        if state["lines"]:
            scene.lines(buf.w, width=2.0, color=(0.35, 0.35, 0.35), vertex_count=state["lines"])
        canvas.set_background_color((1.0, 1.0, 1.0))
        canvas.scene(scene)
        with gui.sub_window(source.name, 0.01, 0.01, 0.6, 0.17):
            gui.text(f"{source.label()}  t = {state['time']:.4f} s  colour {COLOR_CYCLE[mode]}"
                     + ("  (paused)" if paused else ""))
            gui.text("drag: orbit  =/-: zoom  space: pause  n: step  c: colour  p: screenshot  w: write")
            if message:
                gui.text(message)
        if state.pop("shoot", False):
            path = os.path.join(shots, f"view-{source.name}-{shot:03d}.png")
            os.makedirs(shots, exist_ok=True)
            window.save_image(path)
            with open(path + ".json", "w") as f:
                json.dump(dict(view=np.asarray(camera.get_view_matrix()).tolist(),
                               projection=np.asarray(camera.get_projection_matrix(width / height)).tolist(),
                               width=width, height=height, time=state["time"], label=source.label(),
                               eye=eye.tolist(), target=target.tolist()), f)
            message = f"saved {path}"
            shot += 1
        window.show()
    source.close()
    return 0


def replay(window, run: str, color: str = "species", fps: float = 30.0, paused: bool = False,
           shots: str = ".") -> int:  # pragma: no cover - needs a display
    """Replay run file ``run`` in ``window`` until it is closed (:func:`run_window`)."""
    return run_window(window, RunFrames(run), color, fps, paused, shots)
