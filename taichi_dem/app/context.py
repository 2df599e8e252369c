"""What a running scene sees: progress line, signals, and the run context a scene's drive steps.

:class:`RunContext` owns the stepping between output times (frames, series, checkpoints), the
accounting of particles that leave (``left_time``, ``left_position``, ``mass_in = mass_inside +
mass_out`` exactly, in rationals) and removal of particles; :class:`Progress` prints the progress
line on stderr; :class:`StopSignals` turns SIGINT/SIGTERM into a stop after the current step.
"""
from __future__ import annotations

import math
import signal
import sys
import threading
import time as _time
from fractions import Fraction

import numpy as np


def live_particle_steps(left_time, t_start: float, t_end: float, steps: int) -> float:
    """Particle-steps of the segment [t_start, t_end] of ``steps`` steps, a particle counted only while
    it is in the run: one removed at ``left_time`` (NaN: still in) counts the part of the segment before
    that. Without removal it is n * steps."""
    left = np.asarray(left_time, float)
    if not t_end > t_start:
        return float(len(left) * steps)
    inside = (np.where(np.isnan(left), t_end, left) - t_start) / (t_end - t_start)
    return float(steps * np.clip(inside, 0.0, 1.0).sum())


class Progress:
    """A one-line progress report on stderr every ``every`` wall seconds: sim time, rate, ETA."""

    def __init__(self, total_time: float, n_particles: int, enabled: bool = True, every: float = 2.0):
        self.total, self.n, self.enabled, self.every = total_time, n_particles, enabled, every
        self.t0 = _time.perf_counter()
        self.last = self.t0
        self.steps0 = 0
        self.time0 = 0.0

    def resume_from(self, sim_time: float, steps: int):
        """Count rate and ETA from here (a resumed run: its clock and step count do not start at 0)."""
        self.time0, self.steps0 = float(sim_time), int(steps)

    def update(self, sim_time: float, steps: int, force: bool = False, left_time=None):
        """``left_time`` (the run's removal times, NaN for a particle still in): the rate counts a
        removed particle only up to its removal (:func:`live_particle_steps`); None: every particle."""
        now = _time.perf_counter()
        if not self.enabled or (now - self.last < self.every and not force):
            return
        self.last = now
        wall = now - self.t0
        n_steps = steps - self.steps0
        done = self.n * n_steps if left_time is None else live_particle_steps(left_time, self.time0, sim_time, n_steps)
        rate = done / wall if wall > 0 else 0.0
        span = self.total - self.time0
        frac = (sim_time - self.time0) / span if span > 0 else 1.0
        eta = max(0.0, wall * (1 - frac) / frac) if frac > 0 else float("nan")
        sys.stderr.write(f"\r  t = {sim_time:.4f} / {self.total:.4f} s  {rate:.3g} particle-steps/s  "
                         f"ETA {eta:.0f} s   ")
        sys.stderr.flush()
        if force:
            sys.stderr.write("\n")


class RunInterrupted(Exception):
    """SIGINT or SIGTERM arrived; raised after the step that was running when it came."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class RunContext:
    """What a scene's run loop has at hand."""

    def __init__(self, scene, values, sim, writer, duration, frames_every, series_every, progress,
                 checkpoint_every=None, rng=None):
        self._sim, self._steps_before, self._count0 = None, 0, 0
        self.scene, self.values, self.sim, self.writer = scene, values, sim, writer
        self.duration, self.frames_every, self.series_every = duration, frames_every, series_every
        self.progress = progress
        self.checkpoint_every, self.rng = checkpoint_every, rng
        self.history: dict = {"time": []}
        self.next_frame = 0.0
        self.next_series = 0.0
        self.next_checkpoint = checkpoint_every if checkpoint_every else math.inf
        self.left_time = np.full(sim.n, np.nan)
        self.left_position = np.full((sim.n, 3), np.nan)
        times = scene.sample_times(values, duration) if getattr(scene, "sample_times", None) is not None else ()
        self.sample_times = sorted(float(t) for t in times)   # series also recorded exactly then (s)
        self.stop = None                 # a StopSignals: its signum is set by the signal handler
        self.done = False                # the scene's done() said the run has reached its end

    @property
    def sim(self):
        return self._sim

    @sim.setter
    def sim(self, sim):
        """Also a Simulation a drive swaps in steps through the guard: every run loop, the generic one
        or a scene's drive(), stops after the step during which a signal came. The steps the one before
        took while it was the context's stay counted (:meth:`steps_done`)."""
        if sim is not self._sim:
            if self._sim is not None:
                self._steps_before += self._sim.step_count - self._count0
            self._count0 = sim.step_count
        self._sim = sim
        if getattr(sim, "_run_guard", None) is not self:
            step = sim.step

            def guarded_step(n: int = 1):
                step(n)
                if self.stop is not None and self.stop.signum is not None:
                    raise RunInterrupted(self.stop.signum)
            sim.step = guarded_step
            sim._run_guard = self

    def steps_done(self) -> int:
        """Steps of the run so far: the current Simulation's count, plus the steps of every one a drive
        swapped out, each counted while it was the context's (a resumed run's restored count included)."""
        return self._steps_before + self._sim.step_count - self._count0

    @property
    def mass(self) -> np.ndarray:
        return np.asarray(self.sim.model.particles.mass, float)

    # --------------------------------------------------------------- particles accounted for
    def check_particles(self) -> int:
        """Mark not alive every particle at a non-finite position or beyond a wall by more than its
        bounding radius, recording when and where; returns how many were marked (then rebuilds)."""
        sim = self.sim
        alive = sim.state.alive.to_numpy().astype(bool)
        x = sim.state.pos.to_numpy()[sim.state.buffer].astype(float)
        br = np.asarray(sim.model.particles.bounding_radius, float)
        bad = ~np.all(np.isfinite(x), axis=1)
        off = np.asarray(sim.container_motion(sim.time)[0], float)
        xs = np.where(np.isfinite(x), x, 0.0)
        for (point, normal, moves), until, wall in zip(sim.planes, sim.plane_until, sim.model.planes):
            if sim.time >= until:           # a gate that has opened
                continue
            gap = (xs - (np.asarray(point) + (off if moves else 0.0))) @ np.asarray(normal)
            bad |= (gap < -br) & wall.covers(xs - (off if moves else 0.0))
        if sim.cyl is not None:
            cx, cy, rad, moves = sim.cyl
            o = off if moves else np.zeros(3)
            rho = np.hypot(xs[:, 0] - cx - o[0], xs[:, 1] - cy - o[1])
            bad |= rad - rho < -br
        new = np.nonzero(bad & alive)[0]
        self._record_left(x)            # removed by a drive since the last frame: recorded now
        if len(new) == 0:
            return 0
        self.remove(new, x)
        return len(new)

    def remove(self, indices, positions=None):
        """Take particles out of the run on purpose (or because they left): not alive, with the
        current time and their place recorded; the neighbour lists are rebuilt."""
        sim = self.sim
        alive = sim.state.alive.to_numpy().astype(bool)
        alive[np.asarray(indices, int)] = False
        sim.state.alive.from_numpy(alive.astype(np.int32))
        sim.rebuild()
        self._record_left(positions)

    def _record_left(self, x=None):
        sim = self.sim
        if len(self.left_time) != sim.n:        # a drive swapped in a Simulation of another size
            k = sim.n - len(self.left_time)
            self.left_time = np.concatenate([self.left_time, np.full(k, np.nan)])[:sim.n]
            self.left_position = np.concatenate([self.left_position, np.full((k, 3), np.nan)])[:sim.n]
        alive = sim.state.alive.to_numpy().astype(bool)
        new = np.nonzero(~alive & np.isnan(self.left_time))[0]
        if len(new) == 0:
            return
        if x is None:
            x = sim.state.pos.to_numpy()[sim.state.buffer].astype(float)
        removed = sim.removed_at.to_numpy()[new]          # a sink's removal time (-1: none)
        self.left_time[new] = np.where(removed >= 0.0, removed, sim.time)
        self.left_position[new] = x[new]
        if self.writer is not None:
            for i in new:
                self.writer.mark_left(int(i), float(self.left_time[i]), x[i])

    def mass_series(self) -> dict:
        alive = self.sim.state.alive.to_numpy().astype(bool)
        return dict(mass_in=math.fsum(self.mass), mass_inside=math.fsum(self.mass[alive]),
                    mass_out=math.fsum(self.mass[~alive]))

    def check_mass_balance(self):
        """mass in = mass inside + mass out, exactly; every particle not alive has its time of leaving."""
        self._record_left()
        alive = self.sim.state.alive.to_numpy().astype(bool)
        exact = [sum(map(Fraction, self.mass[sel]), Fraction(0)) for sel in (np.ones_like(alive), alive, ~alive)]
        if exact[0] != exact[1] + exact[2]:
            raise RuntimeError("mass balance violated: mass in != mass inside + mass out")
        if not np.array_equal(~alive, np.isfinite(self.left_time)):
            raise RuntimeError("particle bookkeeping: a particle alive has a time of leaving")

    # --------------------------------------------------------------- output
    def write_frame(self):
        self.check_particles()
        if self.writer is not None:
            self.writer.write_frame(self.sim.read())

    def write_checkpoint(self):
        if self.writer is not None:
            self.writer.write_checkpoint(self.sim, rng_state=self.rng, config=self.values, extra=self.schedule())

    def schedule(self) -> dict:
        return dict(end_time=self.duration, frames_every=self.frames_every, series_every=self.series_every,
                    checkpoint_every=self.checkpoint_every, next_frame=self.next_frame, next_series=self.next_series,
                    next_checkpoint=self.next_checkpoint, left_time=self.left_time, left_position=self.left_position)

    def record_series(self):
        self.sim.check_health()     # the guard: stop on runaway overlap or speed (frames so far are kept)
        vals = self.scene.series(self.sim, self.values) if self.scene.series is not None else {}
        vals = {**vals, **self.mass_series()}
        self.history["time"].append(self.sim.time)
        for k, v in vals.items():
            self.history.setdefault(k, []).append(v)
        if self.writer is not None:
            self.writer.write_series(self.sim.time, vals)
        if getattr(self.scene, "done", None) is not None:
            self.done = bool(self.scene.done(self.sim, self.values, self.history))

    def finish(self):
        """The final frame (and series value) of a run, ended or interrupted, unless written already:
        the scheduled one when due, so that a resumed run does not write it again, else one off the
        schedule."""
        sim, eps = self.sim, 0.5 * self.sim.dt
        w = self.writer
        written = w is not None and w.n_frames > 0 and abs(w.f["frames/time"][-1] - sim.time) <= eps
        if sim.time >= self.next_frame - eps:
            self.next_frame += self.frames_every
        if not written:          # a scene's drive may have written it (impact: the frame at the apex)
            self.write_frame()
        if sim.time >= self.next_series - eps:
            self.record_series()
            self.next_series += self.series_every

    def advance_to(self, t_end: float):
        """Step until t_end (s), writing frames and series on schedule, and the series also at each of
        the scene's ``sample_times(values)`` exactly (an observable named for a time is taken then);
        earlier when the scene's ``done(sim, values, history)``, asked at every series sample, says so."""
        sim = self.sim
        eps = 0.5 * sim.dt
        while sim.time < t_end - eps and not self.done:
            self._write_due(eps)
            if sim.time >= self.next_checkpoint - eps:
                self.next_checkpoint += self.checkpoint_every
                self.write_checkpoint()
            target = min(t_end, self.next_frame, self.next_series, self.next_checkpoint,
                         self.sample_times[0] if self.sample_times else math.inf)
            n = max(1, int(round((target - sim.time) / sim.dt)))
            sim.step(n)
            self.progress.update(sim.time, self.steps_done(), left_time=self.left_time)
        self._write_due(eps)

    def steps_to_next_output(self) -> int:
        """Steps (at least 1) until the next scheduled frame or series value: a scene's own drive caps
        its steps with it and calls :meth:`write_due` after them, so that its run keeps the schedule."""
        target = min(self.next_frame, self.next_series)
        return max(1, int(round((target - self.sim.time) / self.sim.dt)))

    def write_due(self):
        """The frame and the series value due at the current time (a scene's drive, after its steps)."""
        self._write_due(0.5 * self.sim.dt)

    def _write_due(self, eps: float):
        """The frame and the series value that are due at the current time (within eps seconds)."""
        if self.sim.time >= self.next_frame - eps:
            self.write_frame()
            self.next_frame += self.frames_every
        if self.sim.time >= self.next_series - eps:
            self.record_series()
            self.next_series += self.series_every
        while self.sample_times and self.sim.time >= self.sample_times[0] - eps:
            t = self.sample_times.pop(0)
            recorded = self.history["time"] and abs(self.history["time"][-1] - self.sim.time) <= eps
            if abs(self.sim.time - t) <= eps and not recorded:   # passed before a resume: not again
                self.record_series()


class StopSignals:
    """SIGINT/SIGTERM handlers that only take note; the run loop stops after the current step."""

    def __init__(self):
        self.signum = None
        self.old = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self.old[sig] = signal.signal(sig, self._note)
        return self

    def _note(self, signum, frame):
        self.signum = signum

    def __exit__(self, *exc):
        for sig, h in self.old.items():
            signal.signal(sig, h)
