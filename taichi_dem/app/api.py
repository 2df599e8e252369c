"""The Python API (``taichi_dem.run``, ``taichi_dem.Simulation``, ``taichi_dem.open_run``); docs/api.md.

A thin facade over the engine: :class:`Simulation` holds an engine simulation
(:class:`taichi_dem.engine.Simulation`, the ``engine`` attribute) and offers what a script or a
notebook needs: stepping for a simulated time, the state as NumPy arrays and back, particles added
and removed, forces and contacts, callbacks every N steps, images and a run file. Taichi is
initialised here, on first use (``arch``, ``precision``, ``threads``), never on import.
"""
from __future__ import annotations

import math
import os
import shutil
import tempfile
from typing import Callable

import numpy as np

from ..engine import Model, Particles, runtime
from ..engine import Simulation as _EngineSimulation
from ..engine.params import ParameterError
from ..io.run import Run
from .registry import as_registry
from .state_edits import engine_with, write_state

# state keys (docs/api.md): per particle, N rows, all particles ever created (removed ones have alive False)
STATE_KEYS = ("position", "velocity", "angular_velocity", "orientation", "alive", "radius", "half_shaft", "mass",
              "species", "tag")
WRITABLE = ("position", "velocity", "angular_velocity", "orientation")


def open_run(path: str) -> Run:
    """A run file as Python objects: frames, series, config and result (:class:`taichi_dem.io.run.Run`)."""
    return Run(path)


def _scene_and_registry(scene, registry):
    """(scene object, registry holding it) for a scene name or a scene object."""
    if isinstance(scene, str):
        reg = as_registry(registry)
        return reg.get(scene), reg
    if not hasattr(scene, "build") or not hasattr(scene, "resolve"):
        raise ParameterError(f"scene {scene!r} is neither a scene name nor a scene (taichi_dem.scenes.base.Scene)")
    return scene, as_registry({scene.name: scene})


def run(scene, preset: str | None = None, *, duration: float | None = None, out: str | None = None,
        seed: int = 0, frames_every: float | None = None, arch: str = "cpu", precision: str = "f32",
        threads: int | None = None, overwrite: bool = False, progress: bool = False, registry=None,
        **overrides) -> tuple[dict, Run]:
    """Run a scene as ``taichi-dem run`` does; returns ``(result, run)``.

    scene: a scene name (``taichi-dem list``) or a scene object of one's own (docs/api.md);
    preset: one of its presets; overrides: parameter values (``restitution=0.8``), as ``--set``.
    out: the run file (default: a temporary one, read into memory and deleted: ``run.path`` is
    then None). result: the ``--json`` object (dict); run: the run file read
    (:class:`taichi_dem.io.run.Run`). Raises ParameterError on bad input before compiling."""
    from .runner import run_scene

    obj, reg = _scene_and_registry(scene, registry)
    tmp = None
    if out is None:
        tmp = tempfile.mkdtemp(prefix="taichi-dem-")
        out = os.path.join(tmp, f"{obj.name}.h5")
    try:
        result = run_scene(obj.name, preset, overrides, duration=duration, out=out, frames_every=frames_every,
                           arch=arch, precision=precision, seed=seed, progress=progress, overwrite=overwrite,
                           threads=threads, registry=reg)
        data = Run(out)
        if tmp is not None:
            for k in data.frames:        # into memory before the file goes
                data.frames[k]
            data.path = None
        return result, data
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


class Simulation:
    """A scene on Taichi fields, stepped from Python.

    ``Simulation(scene, preset=None, *, seed=0, arch="cpu", precision="f32", threads=None, **overrides)``:
    scene is a scene name, a scene object or a ready :class:`taichi_dem.engine.Model`
    (``preset``/``overrides`` then do not apply). The first Simulation initialises Taichi with
    ``arch``/``precision``/``threads``; one of other options resets Taichi (older Simulations die).

    - ``time`` (s), ``dt`` (s), ``n`` (particles, removed ones included), ``step_count``;
    - :meth:`run` (a simulated time), :meth:`step` (steps); :meth:`every` (a callback every N steps);
    - :meth:`state` / :meth:`set_state` (NumPy arrays, keys in ``STATE_KEYS``);
    - :meth:`add` / :meth:`remove` particles; :meth:`forces`, :meth:`contacts`, :meth:`energies`;
    - :meth:`render` an image; :meth:`record` frames and checkpoints into a run file;
    - ``model`` (the static description), ``values`` (the scene's parameters), ``engine`` (the
      engine's Simulation, for what this facade does not offer).
    """

    def __init__(self, scene, preset: str | None = None, *, seed: int = 0, arch: str = "cpu", precision: str = "f32",
                 threads: int | None = None, registry=None, **overrides):
        self.rng = np.random.default_rng(seed)
        if isinstance(scene, Model):
            if preset is not None or overrides:
                raise ParameterError("a Model takes no preset or parameter overrides")
            self.scene, self.values, model = None, {}, scene
        else:
            self.scene, _ = _scene_and_registry(scene, registry)
            self.values = self.scene.resolve(preset, overrides)
            model = self.scene.build(self.values, self.rng)
        self.preset = preset
        model.validate()                                  # one-line errors before Taichi starts
        runtime.ensure(arch=arch, precision=precision, threads=threads)
        self.engine = _EngineSimulation(model)
        self._steps_before = 0                            # steps of engine simulations replaced by add()
        self._callbacks: list[list] = []                  # [every, fn, next step]
        self._recorder = None

    # ------------------------------------------------------------------ time
    @property
    def model(self) -> Model:
        return self.engine.model

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return self.engine.time

    @property
    def dt(self) -> float:
        return self.engine.dt

    @property
    def n(self) -> int:
        return self.engine.n

    @property
    def step_count(self) -> int:
        return self._steps_before + self.engine.step_count

    def step(self, n: int = 1) -> "Simulation":
        """Advance n steps, calling the callbacks that fall due (see :meth:`every`)."""
        self._advance(int(n))
        return self

    def run(self, duration: float) -> "Simulation":
        """Advance ``duration`` simulated seconds (rounded to whole steps), calling the callbacks that
        fall due; a callback returning True ends the run early."""
        if not (math.isfinite(duration) and duration >= 0):
            raise ParameterError(f"duration {duration!r} must be a finite number of seconds >= 0")
        self._advance(int(round(duration / self.dt)))
        return self

    def _advance(self, n: int):
        end = self.step_count + n
        while self.step_count < end:
            due = min([c[2] for c in self._callbacks] + [end])
            if due > self.step_count:
                self.engine.step(due - self.step_count)
            stop = False
            for c in list(self._callbacks):
                if c[2] <= self.step_count:
                    c[2] += c[0]
                    stop |= bool(c[1](self))
            if stop:
                break

    def every(self, steps: int, fn: Callable) -> Callable:
        """Call ``fn(sim)`` every ``steps`` steps while :meth:`run` or :meth:`step` advance (as Yade's
        PyRunner, LAMMPS' fix python/invoke), first ``steps`` steps from now. ``fn`` may read and write
        the state, add or remove particles; returning True ends the current run() early. Returns ``fn``
        (for :meth:`remove_callback`)."""
        if int(steps) < 1:
            raise ParameterError(f"every {steps!r} steps: must be >= 1")
        self._callbacks.append([int(steps), fn, self.step_count + int(steps)])
        return fn

    def remove_callback(self, fn: Callable):
        self._callbacks = [c for c in self._callbacks if c[1] is not fn]

    # ------------------------------------------------------------------ state
    def state(self) -> dict:
        """The current state, NumPy arrays of N rows (float64 unless said):

        ``position`` (N, 3) m (shaft centres; periodic ones wrapped into the cell), ``velocity``
        (N, 3) m/s, ``angular_velocity`` (N, 3) rad/s (world frame), ``orientation`` (N, 4)
        quaternion w, x, y, z turning the body z axis (the shaft) into the world, ``alive`` (N,)
        bool, and the constants ``radius``, ``half_shaft`` (m), ``mass`` (kg), ``species``, ``tag``
        (int); ``time`` (s) too."""
        s = self.engine.read()
        p = self.model.particles
        return dict(position=s["position"], velocity=s["velocity"], angular_velocity=s["angular_velocity"],
                    orientation=s["orientation"], alive=s["alive"], radius=p.radius.copy(),
                    half_shaft=p.half_shaft.copy(), mass=p.mass, species=p.species.copy(), tag=p.tag.copy(),
                    time=self.time)

    def set_state(self, **arrays) -> "Simulation":
        """Write back ``position``, ``velocity``, ``angular_velocity`` or ``orientation`` (each all N rows,
        the shapes of :meth:`state`). New velocities are what the next step starts from (the
        leapfrog's half-step velocity is set to them too); new positions or orientations rebuild the
        neighbour lists; contact springs are kept."""
        bad = sorted(set(arrays) - set(WRITABLE))
        if bad:
            raise ParameterError(f"set_state: {', '.join(bad)} cannot be written; writable: {', '.join(WRITABLE)}")
        n = self.n
        vals = {}
        for k, v in arrays.items():
            a = np.asarray(v, float)
            want = (n, 4) if k == "orientation" else (n, 3)
            if a.shape != want:
                raise ParameterError(f"set_state: {k} has shape {a.shape}, expected {want}")
            if not np.all(np.isfinite(a)):
                raise ParameterError(f"set_state: {k} is not all finite")
            vals[k] = a

        write_state(self.engine, self.model.particles, vals)
        if "position" in vals or "orientation" in vals:
            self.engine.rebuild()
        return self

    def remove(self, indices) -> "Simulation":
        """Take particles out: not alive from now on (they stay in the arrays, ``alive`` False). No
        neighbour feels a force from them in the next step: the engine marks the pairs of a particle
        taken out since the last rebuild untouched every step (as for a sink), so no rebuild is needed."""
        idx = np.atleast_1d(np.asarray(indices, int))
        if idx.size and (idx.min() < 0 or idx.max() >= self.n):
            raise ParameterError(f"remove: indices must be in 0..{self.n - 1}")
        alive = self.engine.state.alive.to_numpy()
        alive[idx] = 0
        self.engine.state.alive.from_numpy(alive.astype(np.int32))
        if self._recorder is not None:
            self._recorder._record_left()
        return self

    def add(self, position, radius, *, half_shaft=0.0, density=None, species=0, tag=0, orientation=None,
            velocity=None, angular_velocity=None) -> np.ndarray:
        """Add particles (M rows; scalars broadcast) and return their indices (N .. N+M-1). The engine
        simulation is rebuilt with the larger particle set (a recompile: seconds) from the current
        state: positions, velocities, spins and ``alive`` carry over, the tangential contact springs
        start again from zero. ``density`` defaults to that of the first particle of the species.
        ParameterError where a new particle lies outside the walls or its species has no contact law."""
        if self._recorder is not None:
            raise ParameterError("add: a run file has a fixed particle count; close() the record first")
        old, p = self.engine, self.model.particles
        x = np.asarray(position, float).reshape(-1, 3)
        m = len(x)
        sp = np.broadcast_to(np.asarray(species, np.int32), (m,))
        if density is None:
            known = [p.density[np.flatnonzero(p.species == s)[0]] if np.any(p.species == s) else np.nan for s in sp]
            if np.any(np.isnan(known)):
                raise ParameterError("add: give density for a species no particle has yet")
            density = np.asarray(known)
        new = Particles(position=x, radius=np.broadcast_to(np.asarray(radius, float), (m,)), half_shaft=half_shaft,
                        density=density, species=sp, tag=np.broadcast_to(np.asarray(tag, np.int32), (m,)),
                        orientation=orientation, velocity=velocity, angular_velocity=angular_velocity)
        sim, alive = engine_with(old, new)
        self._steps_before += old.step_count
        self.engine = sim
        return np.arange(len(alive), len(alive) + m)

    # ------------------------------------------------------------------ forces and contacts
    def contacts(self) -> dict:
        """Every touching pair, as the next step sees it: ``pairs`` (M, 2) int (i < j), ``force`` (M, 3) N
        (on j from i; i feels minus it), ``overlap`` (M,) m, ``point`` (M, 3) m (where it acts)."""
        c = self.engine.contact_readout()
        return {k: c[k] for k in ("pairs", "force", "overlap", "point")}

    def forces(self) -> dict:
        """Per-particle forces (N, 3) N of the current state, as the next step applies them:
        ``contact`` (pairs and walls), ``pairs``, ``walls``, ``gravity`` (m g), ``total`` (their sum),
        and ``torque`` (N m, about the centre, pairs and walls). Zero for particles not alive."""
        c = self.engine.contact_readout()
        n = self.n
        fp = np.zeros((n, 3))
        tq = c["wall_torque"].copy()
        i, j = c["pairs"].T
        np.add.at(fp, j, c["force"])
        np.add.at(fp, i, -c["force"])
        if len(i):
            s = self.engine.read()
            x = s["position"]
            np.add.at(tq, j, np.cross(self.engine.min_image_np(c["point"] - x[j]), c["force"]))
            np.add.at(tq, i, np.cross(self.engine.min_image_np(c["point"] - x[i]), -c["force"]))
        alive = self.engine.state.alive.to_numpy().astype(bool)
        g = np.where(alive[:, None], self.model.particles.mass[:, None] * np.asarray(self.model.gravity), 0.0)
        contact = fp + c["wall_force"]
        return dict(contact=contact, pairs=fp, walls=c["wall_force"], gravity=g, total=contact + g, torque=tq)

    def energies(self) -> dict:
        """Kinetic, rotational, gravitational and elastic energy (J): :meth:`taichi_dem.engine.Simulation.energies`."""
        return self.engine.energies()

    # ------------------------------------------------------------------ pictures and files
    def render(self, path: str | None = None, *, view: str = "side", color: str = "species", width: int = 800,
               height: int = 600):
        """An image of the current state (offscreen renderer): ``(image (H, W, 3) uint8 BGR, meta)``; meta
        holds the scale (pixels per metre, origin) that :mod:`taichi_dem.analysis.profile` reads. Writes a
        PNG with that metadata at ``path`` when given."""
        from ..render import particle_colors, render_frame

        s = self.state()
        col = particle_colors(color, s["species"], s["tag"], s["velocity"], self.n)
        off = self.engine.container_motion(self.time)[0]
        from ..render.framing import offset_container

        image, meta = render_frame(s["position"], s["orientation"], s["radius"], s["half_shaft"], col, view=view,
                                   width=width, height=height, container=offset_container(self.model.container, off),
                                   alive=s["alive"])
        meta.update(time=self.time, color=color, scene=self.scene.name if self.scene else "")
        if path:
            from taichi_dem.analysis.imagemeta import write_png

            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
            write_png(path, image, meta)
        return image, meta

    def record(self, path: str, overwrite: bool = False) -> "Simulation":
        """Open run file ``path``: from now on :meth:`write_frame` appends a frame (and a series row
        and a checkpoint) to it, readable at once by ``taichi-dem render``/``view`` and :func:`open_run`;
        :meth:`close` ends it. Scenes only (not a bare Model)."""
        from ..io import RunWriter
        from ..io.walls import wall_geometry
        from .context import Progress, RunContext

        if self.scene is None:
            raise ParameterError("record: a Simulation built from a Model has no scene to name in a run file")
        if self._recorder is not None:
            self.close()
        m, cur = self.model, runtime.current()
        w = RunWriter(path, scene=self.scene.name, preset=self.preset, config=self.values, particles=m.particles,
                      overwrite=overwrite, precision=cur["precision"], walls=wall_geometry(m),
                      meta=dict(seed=0, arch=cur["arch"], precision=cur["precision"], dt=m.dt,
                                n_particles=m.particles.n, container=m.container or {}))
        ctx = RunContext(self.scene, self.values, self.engine, w, self.time, math.inf, math.inf,
                         Progress(0.0, self.n, enabled=False), rng=self.rng)
        ctx.record_series()
        ctx.write_checkpoint()
        ctx.write_checkpoint()
        w.begin_swmr()
        self._recorder = ctx
        return self

    def write_frame(self) -> int:
        """Append the current state to the run file of :meth:`record` as a frame (with a series row and
        a checkpoint); returns the number of frames in it."""
        ctx = self._recorder
        if ctx is None:
            raise ParameterError("write_frame: call record(path) first")
        ctx.duration = self.time
        ctx.write_frame()
        ctx.record_series()
        ctx.write_checkpoint()
        return ctx.writer.n_frames

    def close(self):
        """Close the run file of :meth:`record` (if any)."""
        if self._recorder is not None:
            self._recorder.writer.close()
            self._recorder = None

    def __repr__(self):
        name = self.scene.name if self.scene else "model"
        return f"<taichi_dem.Simulation {name}: {self.n} particles, t = {self.time:.6g} s, dt = {self.dt:.3g} s>"
