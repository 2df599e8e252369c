"""Rendering run files and image sequences (what ``taichi-dem render`` and ``run --render-every`` draw).

Reads the HDF5 run file of SPEC §5 (``format`` "taichi-dem/1"): ``/particles/{species, radius,
half_shaft, mass, tag}`` (N,), ``/frames/{time (F,), position (F, N, 3), orientation (F, N, 4),
velocity (F, N, 3), alive (F, N), container_offset (F, 3)}``; the root attribute ``config`` (JSON)
may hold a ``container`` dict (see :func:`taichi_dem.render.framing.container_segments`), which is
moved by the frame's ``container_offset``.
"""
from __future__ import annotations

import json
import os

import numpy as np

from taichi_dem.analysis.imagemeta import write_png

from ..io import open_run
from . import annotate
from .colors import colors_for, palette
from .framing import VIEWS, offset_container, shaft_axes, world_bounds
from .renderer import render_frame

CLI_COLOR_MODES = ("species", "tag", "speed")
FRAMINGS = ("container", "material")
MATERIAL_MARGIN = 0.08   # framing on the material: its box widened by 8 % of its largest side


def particle_colors(color, species, tag, velocity, n, speed_max=None):
    """BGR colours (N, 3) uint8 of N particles by ``color``: "species", "tag", "speed" (velocities (N, 3)
    m/s, top of the map ``speed_max``), or per-particle values."""
    if color == "species":
        return colors_for("species", species=np.zeros(n, int) if species is None else species)
    if color == "tag":
        return colors_for("tag", tag=np.zeros(n, int) if tag is None else tag)
    if color == "speed":
        return colors_for("speed", speed=np.zeros((n, 3)) if velocity is None else velocity, vmax=speed_max)
    return colors_for("values", values=color)


def read_run_frame(h5_path: str, frame: int = -1) -> dict:
    """One frame of a run file as NumPy arrays plus its container (offset applied).

    Returns dict(frame (resolved index), time, position, orientation, velocity, alive, radius,
    half_shaft, species, tag, container, scene, preset). Raises ``FileNotFoundError`` for a
    missing file, ``IndexError`` for a frame outside the file, ``ValueError`` for a file that is
    not a taichi-dem run.
    """

    if not os.path.isfile(h5_path):
        raise FileNotFoundError(f"no such run file: {h5_path}")
    with open_run(h5_path) as f:
        fmt = f.attrs.get("format", "")
        fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
        if not fmt.startswith("taichi-dem/") or "frames" not in f or "particles" not in f:
            raise ValueError(f"{h5_path} is not a taichi-dem run file (format {fmt!r})")
        frames, parts = f["frames"], f["particles"]
        count = frames["position"].shape[0]
        k = frame + count if frame < 0 else frame
        if not 0 <= k < count:
            raise IndexError(f"frame {frame} is outside {h5_path}, which has {count} frames (0..{count - 1})")
        n = frames["position"].shape[1]

        def frame_array(name, default):
            return np.asarray(frames[name][k]) if name in frames else default

        def particle_array(name, default):
            return np.asarray(parts[name]) if name in parts else default

        config = f.attrs.get("config", "{}")
        config = json.loads(config.decode() if isinstance(config, bytes) else config or "{}")
        cont = f.attrs.get("container", None)
        if cont is not None:   # written by taichi_dem.io.runfile.RunWriter as a JSON root attribute
            config["container"] = json.loads(cont.decode() if isinstance(cont, bytes) else cont) or None
        offset = frame_array("container_offset", np.zeros(3))
        out = dict(
            frame=int(k), time=float(frames["time"][k]) if "time" in frames else float("nan"),
            position=np.asarray(frames["position"][k], dtype=float),
            orientation=frame_array("orientation", None),
            velocity=frame_array("velocity", None),
            alive=frame_array("alive", np.ones(n, bool)).astype(bool),
            radius=np.asarray(parts["radius"], dtype=float),
            half_shaft=particle_array("half_shaft", np.zeros(n)).astype(float),
            species=particle_array("species", np.zeros(n, int)),
            tag=particle_array("tag", np.zeros(n, int)),
            container=offset_container(config.get("container"), offset),
            scene=str(f.attrs.get("scene", "")), preset=str(f.attrs.get("preset", "")),
        )
    return out


def material_bounds(fr: dict, margin: float = MATERIAL_MARGIN):
    """World box [xmin, xmax, ymin, ymax, zmin, zmax] of a frame's live particles (not its container),
    widened by ``margin`` times its largest side: ``--framing material``."""
    alive = np.asarray(fr["alive"], bool)
    n = len(fr["radius"])
    axes = shaft_axes(fr["orientation"], n)
    return world_bounds(fr["position"][alive], axes[alive], fr["radius"][alive], fr["half_shaft"][alive],
                        None, margin=margin)


def _color_key(color: str, fr: dict, speed_max: float) -> dict:
    """What the colour bar (speed) or the legend (species, tag) of a frame shows."""
    if color == "speed":
        return dict(vmin=0.0, vmax=speed_max, quantity="speed", unit="m/s")
    labels = np.unique(np.asarray(fr[color])[np.asarray(fr["alive"], bool)])
    return dict(labels=[int(x) for x in labels], colors=palette(labels, color), quantity=color)


def render_run(h5_path: str, frame: int = -1, view: str = "side", color: str = "species",
               out_png: str | None = None, width: int = 1280, height: int = 720, bounds=None,
               background_bgr=(255, 255, 255), framing: str = "container", time_stamp: bool = False,
               scale_bar: bool = False, color_bar: bool = False):
    """Render frame ``frame`` (negative counts from the end) of a run file; returns (image, meta).

    color: ``species``, ``tag`` or ``speed`` (viridis from 0 to the frame's fastest particle).
    framing: ``container`` (the container and the particles, the default) or ``material`` (the live
    particles only, :func:`material_bounds`); ``bounds`` given overrides both. time_stamp, scale_bar,
    color_bar: annotations in strips the framing leaves free (:mod:`taichi_dem.render.annotate`; a
    colour bar for speed, a legend of the colours for species and tag). Writes ``out_png`` (with its
    metadata chunk and JSON sidecar, :func:`analysis.imagemeta.write_png`) when given. Raises as
    :func:`read_run_frame`, and ``ValueError`` on an unknown colour mode or framing.
    """
    if color not in CLI_COLOR_MODES:
        raise ValueError(f"colour mode {color!r} is not one of {', '.join(CLI_COLOR_MODES)}")
    if framing not in FRAMINGS:
        raise ValueError(f"framing {framing!r} is not one of {', '.join(FRAMINGS)}")
    fr = read_run_frame(h5_path, frame)
    n = len(fr["radius"])
    speed_max = None
    if color == "speed" and fr["velocity"] is not None and n:
        speed_max = float(np.linalg.norm(np.asarray(fr["velocity"], float).reshape(n, 3), axis=1).max())
    colors = particle_colors(color, fr["species"], fr["tag"], fr["velocity"], n, speed_max)
    used = "bounds" if bounds is not None else framing
    if bounds is None and framing == "material":
        if np.any(fr["alive"]):
            bounds = material_bounds(fr)
        else:
            used = "container"   # nothing left to frame on
    reserved = annotate.reserve(width, height, time_stamp, scale_bar, color_bar)
    image, meta = render_frame(fr["position"], fr["orientation"], fr["radius"], fr["half_shaft"], colors,
                               view=view, width=width, height=height, bounds=bounds,
                               container=fr["container"], alive=fr["alive"], background_bgr=background_bgr,
                               reserve_px=reserved)
    meta.update(source=os.path.basename(h5_path), frame=fr["frame"], time=fr["time"], color=color,
                scene=fr["scene"], preset=fr["preset"], framing=used)
    if time_stamp or scale_bar or color_bar:
        annotate.annotate(image, meta, reserved, time=fr["time"] if time_stamp else None, scale_bar=scale_bar,
                          color_bar=_color_key(color, fr, speed_max or 0.0) if color_bar else None)
    if out_png:
        d = os.path.dirname(os.path.abspath(out_png))
        os.makedirs(d, exist_ok=True)
        write_png(out_png, image, meta)
    return image, meta


class ImageSequenceWriter:
    """Numbered PNGs ``DIR/PREFIX_00000.png``, ... of a running simulation (``run --render-every``).

    The framing (``bounds``) is fixed by the first frame unless given, so that every image of
    the sequence has the same scale and origin. ``speed_max`` (m/s) fixes the top of the
    speed colormap (default: each frame's fastest particle).
    """

    def __init__(self, directory: str, prefix: str = "frame", view: str = "side", color: str = "species",
                 width: int = 1280, height: int = 720, bounds=None, container: dict | None = None,
                 background_bgr=(255, 255, 255), speed_max: float | None = None):
        if view not in VIEWS:
            raise ValueError(f"view {view!r} is not one of {', '.join(VIEWS)}")
        if color not in CLI_COLOR_MODES:
            raise ValueError(f"colour mode {color!r} is not one of {', '.join(CLI_COLOR_MODES)}")
        self.directory, self.prefix, self.view, self.color = directory, prefix, view, color
        self.width, self.height, self.bounds, self.container = int(width), int(height), bounds, container
        self.background_bgr, self.speed_max = background_bgr, speed_max
        self.count = 0
        self.paths: list[str] = []
        os.makedirs(directory, exist_ok=True)

    def write(self, time, positions, orientations, radius, half_shaft=None, species=None, tag=None,
              velocity=None, alive=None, container: dict | None = None) -> str:
        """Render and write the next image; returns its path. Arrays as :func:`render_frame`."""
        positions = np.asarray(positions, dtype=float).reshape(-1, 3)
        n = len(positions)
        container = self.container if container is None else container
        radius = np.broadcast_to(np.asarray(radius, dtype=float), (n,))
        hs = np.zeros(n) if half_shaft is None else np.broadcast_to(np.asarray(half_shaft, dtype=float), (n,))
        if self.bounds is None:
            live = slice(None) if alive is None else np.asarray(alive, dtype=bool)
            self.bounds = world_bounds(positions[live], shaft_axes(orientations, n)[live], radius[live],
                                       hs[live], container)
        colors = particle_colors(self.color, species, tag, velocity, n, self.speed_max)
        image, meta = render_frame(positions, orientations, radius, hs, colors, view=self.view,
                                   width=self.width, height=self.height, bounds=self.bounds,
                                   container=container, alive=alive, background_bgr=self.background_bgr)
        meta.update(time=float(time), frame=self.count, color=self.color)
        path = os.path.join(self.directory, f"{self.prefix}_{self.count:05d}.png")
        os.makedirs(self.directory, exist_ok=True)      # again: the folder may have been removed mid-run
        write_png(path, image, meta)
        self.count += 1
        self.paths.append(path)
        return path
