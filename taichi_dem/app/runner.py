"""Running a scene headless: validate, build, step, write frames and series, report.

``run_scene`` is what ``taichi-dem run`` calls; the returned dict is its ``--json`` line.

Runs survive: a checkpoint (the complete state, see :mod:`taichi_dem.io.checkpoint`) goes into the
run file every ``checkpoint_every`` simulated seconds and at exit; SIGINT/SIGTERM end the run after
the current step with a final frame and checkpoint; ``run_scene(resume=RUN.h5)`` continues it in
the same file. Particles are accounted for: at frame time a particle at a non-finite position or
beyond a wall by more than its bounding radius is marked not alive (time and place recorded), and
every run's series hold ``mass_in`` (the initial total), ``mass_out`` (particles not alive) and
``mass_inside``, with mass_in = mass_inside + mass_out checked exactly (in rationals) at the end.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time as _time

import numpy as np

from ..engine import Simulation, runtime
from ..engine.params import ParameterError
from ..io import RunWriter, get_json, latest_checkpoint, open_run, restore_checkpoint
from ..io.runfile import read_series
from ..io.faults import NoRoom
from ..io.walls import wall_geometry
from . import preflight
from .context import Progress, RunContext, RunInterrupted, StopSignals, live_particle_steps
from .registry import as_registry


class RunComplete(Exception):
    """``resume`` of a run that reached its end, without ``duration``: nothing to do, nothing written."""

    def __init__(self, path: str, time: float, result: dict):
        super().__init__(f"{path} is already complete (t = {time:.6g} s, its end); nothing changed; "
                         f"--duration S continues it for S more seconds")
        self.path, self.time, self.result = path, time, result


def _resume_setup(path: str, duration, checkpoint_every, scenes):
    """Scene, values, seed, options and the checkpoint to continue from, read from a run file."""
    from ..io import is_marked_open, repair
    from ..io.repair import read_whole
    from ..io.faults import DamagedRunFile, cut_damage
    from ..io.salvage import READ_ERRORS

    cut = cut_damage(path)
    if cut:
        from ..io.repair import tail_only
        from ..io.salvage import survey

        sv = survey(path)
        try:
            mid_write = is_marked_open(path) and not sv["problems"] and tail_only(path, sv["copy"])
        finally:
            os.unlink(sv["copy"])
        if not mid_write:
            raise ParameterError(_damaged_line(path, cut, sv))
        r = repair(path)      # a run stopped mid-write (disk full): its last flush never reached the disk
        print(f"taichi-dem: note: {path}: the run that wrote it stopped mid-write; repaired, kept {r['frames']} "
              f"frames", file=sys.stderr)
    try:
        f = open_run(path)
        with f:
            a = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
            slot, info = latest_checkpoint(f)
            if slot is None:
                raise ParameterError(f"--resume {path}: the file holds no complete checkpoint")
            extra = get_json(f["checkpoint"][slot], "extra")
            f["checkpoint"][slot].visititems(read_whole)   # every part reads
            stored = a.get("result")
    except DamagedRunFile as e:
        raise ParameterError(_damaged_line(path, e.what.split("; 'taichi-dem repair")[0])) from None
    except READ_ERRORS as e:
        if not os.path.exists(path):
            raise
        raise ParameterError(_damaged_line(path, f"a part does not read ({str(e).splitlines()[0]})")) from None
    scene = scenes.get(a["scene"])
    if scene.drive is not None:
        raise ParameterError(f"--resume: scene {scene.name} runs its own loop (drive) and cannot be resumed; "
                             "run it again")
    values = scene.resolve(None, json.loads(a["config"]))
    t_c = float(info["time"])
    if duration is None and stored and t_c >= float(extra["end_time"]) - 0.5 * float(a["dt"]):
        raise RunComplete(path, t_c, json.loads(stored))
    end = float(extra["end_time"]) if duration is None else t_c + float(duration)
    if checkpoint_every is not None:
        extra["checkpoint_every"] = checkpoint_every
        extra["next_checkpoint"] = t_c + checkpoint_every
    return scene, values, a, slot, t_c, end, extra


def _damaged_line(path: str, what: str, survey: dict | None = None) -> str:
    """--resume of a damaged file: what is damaged, whether a checkpoint survived, what to do."""
    if survey is None:
        from ..io.salvage import survey as look

        survey = look(path)
        os.unlink(survey["copy"])
    c, k = survey["checkpoint"], survey["frames"]
    if c is not None:
        return (f"--resume {path}: the file is damaged ({what}); a checkpoint survived (t = {c['time']:.6g} s): "
                f"'taichi-dem repair {path}' keeps it and the {k} frames before the damage, then --resume again")
    return (f"--resume {path}: the file is damaged ({what}); no checkpoint survived: run it again "
            f"('taichi-dem repair {path}' keeps the {k} frames that read)")


def run_scene(scene_name: str | None = None, preset: str | None = None, overrides: dict | None = None, *,
              duration: float | None = None, out: str | None = None, frames_every: float | None = None,
              series_every: float | None = None, arch: str = "cpu", precision: str = "f32", seed: int = 0,
              progress: bool = True, overwrite: bool = False, threads: int | None = None,
              resume: str | None = None, checkpoint_every: float | None = None,
              render_every: float | None = None, render_view: str = "side", render_color: str = "species",
              registry=None) -> dict:
    """Run a scene; returns the result dict (scene, preset, n_particles, steps, sim_time, wall_time,
    particle_steps_per_s, output, observables...). Raises ParameterError on bad input before compiling.

    checkpoint_every: simulated seconds between checkpoints in the run file (default: a tenth of the
    duration; always one at exit). resume: a run file to continue in place, from its latest checkpoint,
    for ``duration`` more seconds (default: to the original end); scene, preset, configuration, seed,
    arch and precision come from the file. A SIGINT/SIGTERM ends the run after the current step with
    a final frame and checkpoint; the result then has ``interrupted`` (the signal's name) and
    ``signal`` (its number). render_every: simulated seconds between side-view images written to
    renders/<run file's name>/ (renders/<scene>/ without ``out``; ``render_view``, ``render_color``), their
    paths in ``renders``; an earlier sequence there is refused unless ``overwrite``, which removes it.
    A ``resume`` of a run that reached its end, without ``duration``, raises :class:`RunComplete`
    (holding the stored result) and changes nothing. registry: the
    scenes to look ``scene_name`` up in (a mapping name -> scene; default the installed ones)."""
    scenes = as_registry(registry)
    if checkpoint_every is not None and not (math.isfinite(checkpoint_every) and checkpoint_every > 0):
        raise ParameterError(f"--checkpoint-every {checkpoint_every!r} must be a positive number of seconds")
    if resume is not None:
        preflight.check_output(resume, resume=True)      # before the file is read (or repaired)
        scene, values, attrs, slot, t_c, duration, extra = _resume_setup(resume, duration, checkpoint_every, scenes)
        preset = attrs.get("preset") or None
        seed, arch, precision = int(attrs["seed"]), str(attrs["arch"]), str(attrs["precision"])
        frames_every, series_every = extra["frames_every"], extra["series_every"]
        checkpoint_every = extra["checkpoint_every"]
        out = resume
    else:
        scene = scenes.get(scene_name)
        values = scene.resolve(preset, overrides)
    if out and resume is None:
        preflight.check_output(out, overwrite=overwrite)   # before the model: a canister's fill takes minutes
    rng = np.random.default_rng(seed)
    model, footprint = preflight.build_model(scene, values, rng, precision, arch)
    if duration is None:
        duration = float(scene.duration(values))
    wanted = scene.schedule(values) if getattr(scene, "schedule", None) is not None else {}
    if frames_every is None:
        frames_every = wanted.get("frames_every")
    if series_every is None:
        series_every = wanted.get("series_every")
    if not (duration >= 0 and math.isfinite(duration)):
        raise ParameterError(f"--duration {duration!r} must be a finite number of seconds >= 0")
    if frames_every is None:
        frames_every = max(duration / 20.0, model.dt) if duration > 0 else 1.0
    if not frames_every > 0:
        raise ParameterError(f"--frames-every {frames_every!r} must be > 0 s")
    if series_every is None:
        series_every = max(min(frames_every, duration / 100.0 if duration > 0 else 1.0), model.dt)
    if checkpoint_every is None and resume is None:
        checkpoint_every = max(duration / 10.0, model.dt) if duration > 0 else None
    if out:
        preflight.warn_disk(out, model, footprint, precision, duration - (t_c if resume is not None else 0.0),
                            frames_every, series_every, new_file=resume is None)
    render_dir = None
    if render_every:
        from .render_hook import default_render_dir, prepare_render_dir

        render_dir = default_render_dir(os.path.splitext(os.path.basename(out))[0] if out else scene.name)
        if resume is None:
            prepare_render_dir(render_dir, overwrite)      # after the run file's refusal above
    runtime.init(arch=arch, precision=precision, threads=threads)
    writer = None
    if resume is None and out:
        definition = dict(scene=scene.name, preset=preset, duration=duration, frames_every=frames_every,
                          checkpoint_every=checkpoint_every, render_every=render_every,
                          color=render_color if render_every else None, seed=seed, arch=arch, precision=precision,
                          set={k: values[k] for k in (overrides or {})})
        writer = RunWriter(out, scene=scene.name, preset=preset, config=values, particles=model.particles,
                           overwrite=overwrite, precision=precision, walls=wall_geometry(model),
                           meta=dict(seed=seed, arch=arch, precision=precision, dt=model.dt,
                                     n_particles=model.particles.n, container=model.container or {},
                                     run_config=definition))
    t0 = _time.perf_counter()
    try:
        with StopSignals() as stop:
            sim = Simulation(model)
            prog = Progress(duration, model.particles.n, enabled=progress)
            ctx = RunContext(scene, values, sim, writer, duration, frames_every, series_every, prog,
                             checkpoint_every=checkpoint_every, rng=rng)
            ctx.stop = stop
            hook = None
            if render_every:
                from .render_hook import attach_render_every

                hook = attach_render_every(ctx, render_every, render_dir, view=render_view, color=render_color)
            if resume is not None:
                with open_run(resume) as f:
                    restored = restore_checkpoint(sim, f["checkpoint"][slot])
                # from here to begin_swmr() the file is open in plain write mode: keep it short
                writer = ctx.writer = RunWriter.reopen(resume, after_time=t_c, next_frame=float(extra["next_frame"]),
                                                      next_series=float(extra["next_series"]))
                if restored["rng_state"] is not None:
                    rng.bit_generator.state = restored["rng_state"]
                prog.resume_from(sim.time, ctx.steps_done())
                for k in ("next_frame", "next_series", "next_checkpoint"):
                    setattr(ctx, k, float(extra[k]))
                ctx.left_time = np.array(extra["left_time"], float)
                ctx.left_position = np.array(extra["left_position"], float).reshape(-1, 3)
                writer.f["particles/left_time"][...] = ctx.left_time
                writer.f["particles/left_position"][...] = ctx.left_position
                ctx.history = {k: list(v) for k, v in read_series(writer.f).items()}
            else:
                ctx.record_series()                 # t = 0: creates every series dataset
                ctx.next_series = series_every
                if writer is not None:
                    ctx.write_checkpoint()           # both slots, so that every later write is in place
                    ctx.write_checkpoint()
            if writer is not None:
                writer.begin_swmr()
            steps0, time0 = ctx.steps_done(), sim.time
            interrupted = no_room = None
            try:
                if stop.signum is not None:
                    raise RunInterrupted(stop.signum)
                if scene.drive is not None:
                    extra_obs = scene.drive(ctx) or {}
                else:
                    ctx.advance_to(duration)
                    extra_obs = {}
            except RunInterrupted as e:
                interrupted, extra_obs = e, {}
            except NoRoom as e:
                no_room, extra_obs = e, {}
            if no_room is None:
                try:
                    ctx.finish()                 # ctx.sim: a drive may have swapped in another
                    ctx.write_checkpoint()
                except NoRoom as e:
                    no_room = e
            if no_room is not None:
                keep_final_state(ctx, writer)
            ctx.check_mass_balance()
            sim = ctx.sim
            renders = hook.finish() if hook is not None else None
        prog.update(sim.time, ctx.steps_done(), force=progress, left_time=ctx.left_time)
        wall = _time.perf_counter() - t0
        steps = ctx.steps_done() - steps0
        obs = scene.observables(sim, values, {k: np.asarray(v) for k, v in ctx.history.items()}) \
            if scene.observables else {}
        obs.update(extra_obs)
        m = ctx.mass_series()
        result = dict(scene=scene.name, preset=preset, n_particles=model.particles.n, steps=ctx.steps_done(),
                      sim_time=sim.time, wall_time=wall,
                      particle_steps_per_s=live_particle_steps(ctx.left_time, time0, sim.time, steps) / wall
                      if wall > 0 else 0.0,
                      output=out, arch=arch, precision=precision, seed=seed, **obs,
                      particles_left=int(np.isfinite(ctx.left_time).sum()), **m)
        if renders is not None:
            result["renders"] = renders
        if resume is not None:
            result["resumed_from"] = t_c
        if interrupted is not None:
            result.update(interrupted=str(interrupted), signal=interrupted.signum)
        if no_room is not None:
            result.update(no_room=no_room.reason, no_room_advice=no_room.advice)
        if writer is not None:
            try:
                writer.set_attrs(result=result)
            except NoRoom:
                writer.abandon()
        if no_room is not None:
            try:
                writer.close()
            except NoRoom:
                pass
            result.update(frames_kept=writer.durable_frames, last_frame_time=writer.durable_time,
                          checkpoint_time=writer.durable_checkpoint, closed=not writer.fault)
        return result
    except NoRoom:
        if writer is not None:
            writer.discard()       # before the first frame: the .part file goes (a resumed file stays)
        raise
    finally:
        if writer is not None:
            writer.close()


def keep_final_state(ctx, writer) -> None:
    """After a write failed for lack of room (as after SIGTERM, without the extra frame): free the
    writer's reserve, finish the failed write, then the final checkpoint; where that does not fit
    either, leave the file as the last good flush left it (RunWriter.abandon)."""
    if writer.recover():
        sim, eps = ctx.sim, 0.5 * ctx.sim.dt
        if writer.durable_time is not None and abs(writer.durable_time - sim.time) <= eps \
                and ctx.next_frame <= sim.time + eps:      # the frame that failed is whole now: not again
            ctx.next_frame += ctx.frames_every
        ser = writer.f["series/time"]
        if ser.shape[0] and abs(float(ser[-1]) - sim.time) <= eps and ctx.next_series <= sim.time + eps:
            ctx.next_series += ctx.series_every
        try:
            ctx.write_checkpoint()
            return
        except NoRoom:
            pass
    writer.abandon()
