"""``run --render-every S``: a numbered side-view image sequence of a running scene.

:func:`attach_render_every` hooks a :class:`taichi_dem.app.runner.RunContext` so that an
:class:`taichi_dem.render.frames.ImageSequenceWriter` frame is written every ``S`` simulated seconds
(the first at the current time, then at t0 + k S), into ``renders/<scene>/`` by default::

    hook = attach_render_every(ctx, 0.05)          # before the scene's drive / ctx.advance_to
    ...                                            # run as usual
    paths = hook.finish()                          # renders the final state too, unhooks ctx

How: the context's ``advance_to`` is wrapped so that it stops at each render time (the original
still writes frames and series on its own schedule in between), and its ``write_frame`` so that
drives that step the simulation themselves (``impact``) still get an image whenever a frame is
written past a render time. Each image reads ``ctx.sim`` afresh, so a drive that replaces the
Simulation (``angle_of_repose``) is followed; particle sizes, species and tags come from that
Simulation's model, the container outline from ``model.container`` moved by the state's
``container_offset``. Images carry the scale metadata of :mod:`analysis.imagemeta` (PNG text
chunk and JSON sidecar) and the simulated ``time``; the framing is fixed by the first image
(or ``bounds``) so that the sequence can be played or analysed as a film.
"""
from __future__ import annotations

import os
import re
import sys

from ..engine.params import ParameterError
from ..io import OutputExistsError
from ..render.frames import ImageSequenceWriter
from ..render.framing import offset_container

__all__ = ["RenderEvery", "attach_render_every", "default_render_dir", "prepare_render_dir"]


def default_render_dir(scene_name: str, root: str = "renders") -> str:
    """``renders/<name>`` (relative to the working directory unless ``root`` is absolute); ``run`` names
    it after the run file (runs/rods_box-quick.h5 -> renders/rods_box-quick/)."""
    return os.path.join(root, scene_name)


def _owned_frames(directory: str, prefix: str = "frame") -> list:
    """The images of a sequence in ``directory``: ``PREFIX_NNNNN.png`` and their ``.png.json`` sidecars."""
    if not os.path.isdir(directory):
        return []
    pat = re.compile(rf"{re.escape(prefix)}_\d{{5}}\.png(\.json)?$")
    return sorted(os.path.join(directory, f) for f in os.listdir(directory) if pat.match(f))


def prepare_render_dir(directory: str, overwrite: bool, prefix: str = "frame") -> int:
    """Before a run writes an image sequence into ``directory``: an earlier sequence there is refused
    (``OutputExistsError``, one line) unless ``overwrite``, which removes its images and sidecars (and
    nothing else), so that no frame of a longer earlier run is left among the new ones. Returns the
    number of files removed."""
    old = _owned_frames(directory, prefix)
    if old and not overwrite:
        raise OutputExistsError(f"{directory}/ holds {sum(not f.endswith('.json') for f in old)} images of an "
                                "earlier run; pass --overwrite to replace them")
    for f in old:
        os.remove(f)
    return len(old)


class RenderEvery:
    """The hook :func:`attach_render_every` returns: ``paths`` (images written so far), ``count``,
    ``every`` (s), ``next_time`` (s), :meth:`render_now`, :meth:`finish`."""

    def __init__(self, ctx, every: float, directory: str, **writer_options):
        if not (every > 0 and every < float("inf")):
            raise ParameterError(f"--render-every {every!r} must be a finite number of seconds > 0")
        self.ctx = ctx
        self.every = float(every)
        self.writer = ImageSequenceWriter(directory, **writer_options)
        self.directory = directory
        self.t0 = float(ctx.sim.time)
        self.k = 0                               # index of the next render time t0 + k * every
        self.last_time = None
        self.failed = None                       # the OSError that stopped the images, if any
        self._advance_to = ctx.advance_to        # the bound originals
        self._write_frame = ctx.write_frame
        ctx.advance_to = self.advance_to
        ctx.write_frame = self.write_frame
        ctx.render_hook = self
        self.attached = True

    # ------------------------------------------------------------------ schedule
    @property
    def next_time(self) -> float:
        return self.t0 + self.k * self.every

    @property
    def paths(self) -> list:
        return list(self.writer.paths)

    @property
    def count(self) -> int:
        return self.writer.count

    def _eps(self) -> float:
        return 0.5 * float(self.ctx.sim.dt)

    def render_now(self) -> str | None:
        """Render the current state of ``ctx.sim`` as the next image; returns its path, or None once
        an image could not be written (``failed``: the error, told once on stderr; the run goes on,
        its run file is what matters, and no later image is tried)."""
        sim = self.ctx.sim
        self.last_time = float(sim.time)
        if self.failed is not None:
            return None
        s = sim.read()
        p = sim.model.particles
        container = offset_container(sim.model.container, s.get("container_offset", (0.0, 0.0, 0.0)))
        try:
            return self.writer.write(s["time"], s["position"], s["orientation"], p.radius, p.half_shaft,
                                     species=p.species, tag=p.tag, velocity=s["velocity"], alive=s["alive"],
                                     container=container)
        except OSError as e:
            self.failed = e
            print(f"warning: --render-every stopped at t = {sim.time:.4g} s: could not write an image in "
                  f"{self.directory}/ ({e.strerror or e}); the run goes on without images", file=sys.stderr)
            return None

    def maybe_render(self) -> str | None:
        """Render when the simulation has reached the next render time; skip the times it jumped past."""
        t = float(self.ctx.sim.time)
        if t < self.next_time - self._eps():
            return None
        path = self.render_now()
        while self.next_time <= t + self._eps():
            self.k += 1
        return path

    # ------------------------------------------------------------------ the wrapped context methods
    def advance_to(self, t_end: float):
        """``RunContext.advance_to`` stopping at each render time on the way to ``t_end`` (s)."""
        while True:
            self.maybe_render()
            if self.ctx.sim.time >= t_end - self._eps():
                return
            self._advance_to(min(t_end, self.next_time))

    def write_frame(self):
        self._write_frame()
        self.maybe_render()

    def finish(self, final: bool = True) -> list:
        """Render the final state (unless it was just rendered, or ``final`` is False), restore the
        context's methods; returns the image paths."""
        if final and (self.last_time is None or abs(self.ctx.sim.time - self.last_time) > self._eps()):
            self.render_now()
        if self.attached:
            self.ctx.advance_to = self._advance_to
            self.ctx.write_frame = self._write_frame
            self.attached = False
        return self.paths


def attach_render_every(ctx, every: float, directory: str | None = None, *, view: str = "side",
                        color: str = "species", width: int = 1280, height: int = 720, bounds=None,
                        prefix: str = "frame", speed_max: float | None = None,
                        background_bgr=(255, 255, 255)) -> RenderEvery:
    """Hook ``ctx`` (a :class:`taichi_dem.app.runner.RunContext`) to write an image every ``every``
    simulated seconds into ``directory`` (default ``renders/<scene>/``) as ``PREFIX_00000.png``, ...

    ``view`` side|front|top, ``color`` species|tag|speed, ``width`` x ``height`` pixels, ``bounds``
    [xmin, xmax, ymin, ymax, zmin, zmax] m to frame (default: fixed by the first image),
    ``speed_max`` (m/s) the top of the speed colormap (default: each image's fastest particle).
    Returns the :class:`RenderEvery` hook; call its ``finish()`` after the run.
    Raises ParameterError for ``every`` <= 0 and ValueError for an unknown view or colour mode.
    """
    if directory is None:
        directory = default_render_dir(ctx.scene.name)
    return RenderEvery(ctx, every, directory, prefix=prefix, view=view, color=color, width=width, height=height,
                       bounds=bounds, background_bgr=background_bgr, speed_max=speed_max)
