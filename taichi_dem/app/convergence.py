"""The error of a scene's observables against run time (a work-precision diagram, SPEC §6; the command:
:mod:`.convergence_cli`, ``taichi-dem convergence SCENE``).

The scene's reference observables are computed at dt = t_c / n for several n (t_c: the
shortest contact duration of the model) and in f32 and f64. The finest f64 run is the
reference; every row reports the relative error of each observable against it,
``|x - x_ref| / |x_ref|``, with the wall time of the stepping and particle-steps/s.

Timing: ``wall_time`` is the time spent inside ``Simulation.step`` only (the scene's
own Python bookkeeping between steps is not the integrator's cost), without the kernel
compile: the first ``step`` call of every run compiles, so it is excluded and the
measured time is extrapolated to all steps at the rate of the remaining calls
(``compile_time`` reports what was excluded).

Chaotic observables (``rods_periodic`` mean angle) are an ensemble over seeds: a row gives
the ensemble mean, the error of that mean against the reference ensemble mean and the
standard error of the mean (``stderr``, relative to the reference, combined over the row's
and the reference's ensembles), so a difference below ~2 stderr is not significant.

Running past the stability limit: the engine refuses dt > t_c/10 (``Model.validate``).
The study needs n = 5 on purpose, so it opts in explicitly with
:func:`allow_past_stability_limit`, which returns a :class:`PastLimitModel`: a copy of the
:class:`~taichi_dem.engine.model.Model` whose ``stability_limit()`` is infinite (every other
check of ``validate`` still applies) and whose ``nominal_stability_limit()`` is the
refused limit. Nothing else in the engine is changed; a plain ``Model`` keeps refusing.
"""
from __future__ import annotations

import dataclasses
import math
import sys
import time as _time

import numpy as np

from ..engine import runtime
from ..engine.model import Model
from ..engine.params import ParameterError
from .registry import as_registry

DEFAULT_NS = (5, 10, 20, 40, 80, 160)
DEFAULT_PRECISIONS = ("f32", "f64")


# ---------------------------------------------------------------------------------------------- opt-in
@dataclasses.dataclass
class PastLimitModel(Model):
    """A :class:`Model` that may run with dt past t_c/10, on purpose (convergence and stability
    studies). ``past_stability_limit`` is True; ``nominal_stability_limit()`` is the limit a plain
    Model refuses to pass. Build it with :func:`allow_past_stability_limit`."""

    past_stability_limit = True   # class attribute, not a dataclass field

    def stability_limit(self) -> float:
        return math.inf

    def nominal_stability_limit(self) -> float:
        return Model.stability_limit(self)


def allow_past_stability_limit(model: Model, dt: float | None = None) -> PastLimitModel:
    """Copy of ``model`` (fields shared, not deep-copied) that ``validate`` accepts with any dt > 0;
    ``dt`` replaces the time step when given."""
    kw = {f.name: getattr(model, f.name) for f in dataclasses.fields(Model)}
    if dt is not None:
        kw["dt"] = float(dt)
    return PastLimitModel(**kw)


# ---------------------------------------------------------------------------------------------- scenes
# per scene: preset for --quick (and without), observables, seeds of the ensemble, series period (s)
SCENE_CONFIG = {
    "impact": dict(quick_preset="oblique", full_preset="oblique",
                   observables=("restitution_measured", "normal_restitution", "contact_duration", "max_overlap",
                                "tangential_restitution", "spin_ratio"),
                   seeds=(0,), note="one sphere launched at 1 m/s, 26.6 deg off the normal, onto a plane, sticking "
                                    "(oblique preset: e = 1, mu = 1, k_t/k_n = 2/7; point-contact closed form "
                                    "v_t'/v_t = 3/7, omega' R/v_t = 10/7), deterministic"),
    "bed": dict(quick_preset="quick", full_preset="peers", observables=("settled_bed_top", "kinetic_energy"),
                seeds=(0, 1, 2), series_every=0.005,
                note="reduced bed (quick preset: 384 spheres, 0.35 s pour + 0.1 s shake at Gamma 2), not the "
                     "11 232-sphere peers bed; settled_bed_top at the end of the pour, kinetic_energy at the end; "
                     "a poured bed is chaotic (single-seed differences of ~1-2 % in the top and ~15 % in the "
                     "kinetic energy at every n, f32 and f64), so it is an ensemble over seeds"),
    "rods_periodic": dict(quick_preset="quick", full_preset="quick", observables=("mean_angle",),
                          seeds=(0, 1, 2, 3, 4), ensemble=True,
                          note="chaotic: mean rod angle after the preset's duration, ensemble over seeds "
                               "(mean, standard error)"),
}


def scene_config(name: str) -> dict:
    cfg = dict(quick_preset="quick", full_preset=None, observables=None, seeds=(0,), note="")
    cfg.update(SCENE_CONFIG.get(name, {}))
    return cfg


def _pick_observables(result: dict, wanted) -> dict:
    """Scalar observables of a run result: the ``wanted`` names (or names starting with them), or every
    finite scalar that is not run metadata when ``wanted`` is None."""
    meta = {"n_particles", "steps", "sim_time", "wall_time", "particle_steps_per_s", "seed", "n_contacts",
            "prescribed_restitution", "prescribed_contact_time"}
    scal = {k: float(v) for k, v in result.items()
            if isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and k not in meta}
    if wanted is None:
        return scal
    out = {}
    for w in wanted:
        if w in scal:
            out[w] = scal[w]
        else:
            for k in sorted(scal):
                if k.startswith(w):
                    out[k] = scal[k]
    return out


# ---------------------------------------------------------------------------------------------- one run
def run_at(scene_name: str, n: int, precision: str = "f64", seed: int = 0, preset: str | None = "quick",
           overrides: dict | None = None, arch: str = "cpu", threads: int | None = None,
           series_every: float | None = None, registry=None) -> dict:
    """Run ``scene_name`` once with dt = t_c / n (past the stability limit when n < 10, on purpose).
    Returns the scene's observables plus steps, n_particles, wall_time (stepping only, compile
    excluded), compile_time, particle_steps_per_s and dt."""
    from .context import Progress, RunContext

    scene = as_registry(registry).get(scene_name)
    values = scene.resolve(preset, overrides)
    model = scene.build(values, np.random.default_rng(seed))
    model.validate()                          # the scene as given is valid at its own dt
    tc = model.contact.min_contact_time()
    model = allow_past_stability_limit(model, dt=tc / n)
    duration = float(scene.duration(values))
    if series_every is None:
        series_every = max(duration / 100.0, model.dt) if duration > 0 else 1.0
    runtime.init(arch=arch, precision=precision, threads=threads)
    from ..engine.simulation import Simulation

    sim = Simulation(model)
    calls = []
    step = sim.step

    def timed_step(k: int = 1):
        t0 = _time.perf_counter()
        try:
            step(k)
        finally:
            calls.append((k, _time.perf_counter() - t0))
    sim.step = timed_step                     # instance attribute: times the scene's stepping
    ctx = RunContext(scene, values, sim, None, duration, max(duration, model.dt), series_every,
                     Progress(duration, model.particles.n, enabled=False))
    if scene.drive is not None:
        extra = scene.drive(ctx) or {}
    else:
        ctx.advance_to(duration)
        extra = {}
    obs = scene.observables(sim, values, {k: np.asarray(v) for k, v in ctx.history.items()}) \
        if scene.observables else {}
    obs.update(extra)
    steps = sum(k for k, _ in calls)
    first_k, first_t = calls[0] if calls else (0, 0.0)
    rest_k = steps - first_k
    rest_t = sum(t for _, t in calls[1:])
    if rest_k > 0 and rest_t > 0:
        per_step = rest_t / rest_k
        compile_t = max(first_t - first_k * per_step, 0.0)
        wall = per_step * steps
    else:                                     # a single call: cannot separate the compile
        compile_t, wall = 0.0, first_t
    npart = model.particles.n
    obs.update(steps=steps, n_particles=npart, dt=model.dt, wall_time=wall, compile_time=compile_t,
               particle_steps_per_s=npart * steps / wall if wall > 0 else 0.0)
    return obs


# ---------------------------------------------------------------------------------------------- the study
def _rel(x, ref):
    if x is None or ref is None or not (math.isfinite(x) and math.isfinite(ref)):
        return None
    if ref == 0:
        return abs(x)
    return abs(x - ref) / abs(ref)


def run_convergence(scene: str, ns=DEFAULT_NS, precisions=DEFAULT_PRECISIONS, seeds=None, quick: bool = True,
                    preset: str | None = None, overrides: dict | None = None, observables=None,
                    arch: str = "cpu", threads: int | None = None, progress: bool = True,
                    registry=None) -> dict:
    """Observables of ``scene`` at dt = t_c/n for each n in ``ns`` and precision in ``precisions``.

    Reference: the finest (largest n) f64 run (``f64`` is added to the precisions for it if absent).
    ``seeds``: an ensemble (default: the scene's, e.g. 5 seeds for ``rods_periodic``, one otherwise).
    Returns {"scene", "preset", "note", "reference": {n, precision, values, stderr}, "rows": [
    {n, precision, dt, steps, n_particles, wall_time, compile_time, particle_steps_per_s, values,
    errors: {observable: relative error}, stderr: {observable: relative standard error} (ensembles),
    failed: message or None}]}, rows in the order run.
    """
    cfg = scene_config(scene)
    as_registry(registry).get(scene)        # unknown scene: ParameterError now
    if preset is None:
        preset = cfg["quick_preset"] if quick else cfg["full_preset"]
    if seeds is None:
        seeds = cfg["seeds"]
    seeds = tuple(int(s) for s in seeds)
    wanted = observables if observables is not None else cfg["observables"]
    ns = tuple(sorted({int(n) for n in ns}))
    if not ns or min(ns) < 1:
        raise ParameterError(f"convergence: steps per contact n={ns} must be >= 1")
    precisions = tuple(precisions)
    for p in precisions:
        if p not in runtime.PRECISIONS:
            raise ParameterError(f"convergence: precision {p!r} is not one of f32, f64")
    order = ["f64"] + [p for p in precisions if p != "f64"]   # f64 first: one re-init per precision
    raw = []
    for prec in order:
        for n in (ns if prec in precisions else ns[-1:]):
            runs, failed = [], None
            for seed in seeds:
                if progress:
                    sys.stderr.write(f"  convergence {scene}: n={n} {prec} seed={seed} ...\n")
                    sys.stderr.flush()
                try:
                    runs.append(run_at(scene, n, prec, seed, preset, overrides, arch, threads,
                                       cfg.get("series_every"), registry=registry))
                except (FloatingPointError, RuntimeError) as e:
                    failed = f"{type(e).__name__}: {e}"
                    break
            raw.append((n, prec, runs, failed, prec in precisions))
    ensemble = len(seeds) > 1

    def summary(runs):
        vals = [_pick_observables(r, wanted) for r in runs]
        keys = sorted(set().union(*vals)) if vals else []
        mean, se = {}, {}
        for k in keys:
            xs = np.array([v[k] for v in vals if k in v], float)
            mean[k] = float(np.mean(xs))
            se[k] = float(np.std(xs, ddof=1) / math.sqrt(len(xs))) if len(xs) > 1 else 0.0
        return mean, se

    ref_entry = next(r for r in raw if r[1] == "f64" and r[0] == ns[-1])
    if ref_entry[3] is not None or not ref_entry[2]:
        raise RuntimeError(f"convergence: the reference run (n={ns[-1]}, f64) failed: {ref_entry[3]}")
    ref_mean, ref_se = summary(ref_entry[2])
    rows = []
    for n, prec, runs, failed, listed in raw:
        if not listed:
            continue
        mean, se = summary(runs) if failed is None else ({}, {})
        row = dict(n=n, precision=prec, dt=None, steps=None, n_particles=None, wall_time=None, compile_time=None,
                   particle_steps_per_s=None, values=mean, failed=failed,
                   errors={k: (_rel(mean.get(k), ref_mean[k]) if failed is None else None) for k in ref_mean})
        if runs and failed is None:
            row.update(dt=runs[0]["dt"], steps=int(np.mean([r["steps"] for r in runs])),
                       n_particles=runs[0]["n_particles"],
                       wall_time=float(np.mean([r["wall_time"] for r in runs])),
                       compile_time=float(np.mean([r["compile_time"] for r in runs])),
                       particle_steps_per_s=float(np.mean([r["particle_steps_per_s"] for r in runs])))
        if ensemble:
            row["stderr"] = {k: (math.hypot(se.get(k, 0.0), ref_se[k]) / abs(ref_mean[k])
                                 if failed is None and ref_mean[k] != 0 else None) for k in ref_mean}
        rows.append(row)
    return dict(scene=scene, preset=preset, note=cfg["note"], seeds=list(seeds),
                reference=dict(n=ns[-1], precision="f64", values=ref_mean, **({"stderr": ref_se} if ensemble else {})),
                rows=rows)
