"""Cost of a step of the thesis canister (DosG11 by default) and the walls' share of it.

    python benchmarks/canister_cost.py [--preset DosG11] [--settle 0.3] [--steps 400] [--rounds 3] [--warmup 0.1]
        [--threads 2] [--no-coil-skip] [--set key=value ...] [--from RUN.h5] [--profile] [--weightless] [--json]

Builds the preset, lets the fill fall for ``--settle`` simulated seconds with every wall, then times
``--steps`` steps from that state three ways, in ``--rounds`` interleaved rounds: with every wall
(mesh walls, the coil turning, planes, sink), without the coil, and without the mesh walls (planes
and sink only; the throat's beads then fall out of it). Prints the median particle-steps/s of each,
and the coil's and the meshes' share of a step (stepping only, after each variant's compile).
Without the mesh walls a settled bed falls, and its lists rebuild more often than with them.
``--weightless`` runs the three variants without gravity (the restored state, timed first, keeps
it), but the beads pressed against the walls still move once the walls are gone: on the settled 479 g
canister the step without them was slower still (docs/performance.md). ``--mesh-query`` times the
walls' contact search alone instead.

``--from RUN.h5`` takes the state of a canister run file's latest checkpoint instead of a fall: the
run's own Simulation, springs and lists restored (the model is rebuilt from the file's parameters and
seed, so a 479 g fill takes its 100 s of generation again). It is timed first, as it is, before the
variants. ``--profile`` times that state on the launch path, each phase of a step its own kernel
(Taichi's kernel profiler): the pair pass, the motion pass (the walls' forces and the integration),
the rebuilds, and the host's share.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="DosG11")
    ap.add_argument("--settle", type=float, default=0.3, help="simulated seconds of falling first (s)")
    ap.add_argument("--steps", type=int, default=400, help="steps timed per variant and round")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of the three variants, interleaved")
    ap.add_argument("--warmup", type=float, default=0.1, help="simulated seconds each variant runs before timing (s)")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--no-coil-skip", action="store_true",
                    help="search the coil for every bead at every step (engine/canister_walls.py COIL_SKIP)")
    ap.add_argument("--from", dest="run", default=None, metavar="RUN.h5",
                    help="time the state of this canister run file's latest checkpoint (no fall)")
    ap.add_argument("--profile", action="store_true",
                    help="with --from: the restored state's time per phase, on the launch path")
    ap.add_argument("--no-variants", action="store_true",
                    help="with --from: time the restored state only (no rebuilt variants)")
    ap.add_argument("--weightless", action="store_true",
                    help="the three variants without gravity (the bed still moves where the mesh walls "
                         "held it: see the module doc)")
    ap.add_argument("--mesh-query", action="store_true",
                    help="with --from: also time the mesh walls' contact search alone (MeshWall.query over "
                         "every bead in the restored state, best of 7)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.profile and a.run is None:
        ap.error("--profile needs --from RUN.h5")

    from taichi_dem import scenes
    from taichi_dem.engine import canister_walls
    if a.no_coil_skip:
        canister_walls.COIL_SKIP = False
    from taichi_dem.engine import Particles, Simulation, parse_set, runtime

    sc = scenes.get("canister")
    restored = None
    if a.run is not None:
        values, seed, slot = _run_definition(a.run)
        a.preset, a.settle = f"screw {values.get('screw')}, {values['fill_mass']:g} kg", None
        runtime.init(precision="f32", threads=a.threads, kernel_profiler=a.profile)
        model = sc.build(values, np.random.default_rng(seed))
        sim = Simulation(model, steps_per_launch=1 if a.profile else None, persistent=False if a.profile else None)
        restored = _restore(sim, a.run, slot, a.steps, a.rounds, a.profile)
        if a.mesh_query:
            restored["mesh_query"] = _time_mesh_query(sim, restored["seconds_per_step"])
        fall = 0.0
        if a.no_variants:
            _report_restored(restored, a.json)
            return 0
    else:
        values = sc.resolve(a.preset, {**parse_set(a.set), "settle_time": 0.0})   # the coil turns from t = 0
        runtime.init(precision="f32", threads=a.threads)
        model = sc.build(values, np.random.default_rng(0))
        sim = Simulation(model)
        t0 = time.perf_counter()
        sim.step(max(1, int(round(a.settle / sim.dt))))
        fall = time.perf_counter() - t0
    s = sim.read()
    p = model.particles
    alive = s["alive"]
    parts = Particles(position=s["position"][alive], radius=p.radius[alive], half_shaft=0.0,
                      density=p.density[alive], species=p.species[alive], velocity=s["velocity"][alive],
                      angular_velocity=s["angular_velocity"][alive])
    # the exit gate has opened (its time is past): beads beyond it are pouring, and a model built from
    # this state must not refuse them as outside the gate
    planes = [w for w in model.planes if getattr(w, "until", None) is None]
    variants = {"all walls": dict(planes=planes), "no coil": dict(planes=planes, coils=[]),
                "no mesh walls": dict(planes=planes, meshes=[])}
    if a.weightless:
        for change in variants.values():
            change["gravity"] = (0.0, 0.0, 0.0)
    sims = {}
    for name, change in variants.items():
        sims[name] = Simulation(dataclasses.replace(model, particles=parts, **change))
        # compile, then let the contacts' springs (restarted from zero) and the lists settle: the first
        # 0.08 s of a rebuilt 100 g state ran at twice the time per step of what follows (2026-12-24)
        sims[name].step(max(1, int(round(a.warmup / sims[name].dt))))
    # interleaved rounds, the median of each: drift of a shared machine hits every variant alike (timed
    # one after the other, the first variant measured 46 % slower than the second on 2026-12-24)
    times = {name: [] for name in variants}
    for _ in range(a.rounds):
        for name, v in sims.items():
            t1 = time.perf_counter()
            v.step(a.steps)
            times[name].append((time.perf_counter() - t1) / a.steps)
    rows = {name: dict(seconds_per_step=float(np.median(ts)), particle_steps_per_s=parts.n / float(np.median(ts)),
                       rounds=[float(t) for t in ts]) for name, ts in times.items()}
    full = rows["all walls"]["seconds_per_step"]
    out = dict(preset=a.preset, coil_skip=not a.no_coil_skip, n_particles=int(parts.n), dt=sim.dt, settle_s=a.settle, settle_wall_s=fall,
               steps=a.steps, threads=a.threads, weightless=a.weightless, variants=rows,
               coil_share=1.0 - rows["no coil"]["seconds_per_step"] / full,
               mesh_share=1.0 - rows["no mesh walls"]["seconds_per_step"] / full)
    if restored is not None:
        out["restored"] = restored
    if a.json:
        print(json.dumps(out))
    else:
        where = f"from {a.run}" if a.run else f"after {a.settle:g} s of falling"
        print(f"canister {a.preset}: {parts.n} beads {where} (dt {sim.dt:.3g} s)")
        for name, r in rows.items():
            print(f"  {name:14s} {1e3 * r['seconds_per_step']:8.3f} ms/step  {r['particle_steps_per_s']:.3g} particle-steps/s")
        print(f"  coil's share of a step {out['coil_share']:.1%}, mesh walls' share {out['mesh_share']:.1%}")
        if restored is not None:
            _report_restored(restored, False)
    return 0


def _report_restored(restored: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(dict(restored=restored)))
        return
    print(f"  the run's own state at t = {restored['time']:.4g} s ({restored['alive']} beads), as restored: "
          f"{1e3 * restored['seconds_per_step']:.3f} ms/step, {restored['particle_steps_per_s']:.3g} "
          f"particle-steps/s, {restored['rebuilds_per_step']:.3f} rebuilds a step")
    for k, v in (restored.get("phases") or {}).items():
        print(f"    {k:8s} {v['us_per_step']:9.1f} us/step  {v['share']:.1%}")
    mq = restored.get("mesh_query")
    if mq:
        print(f"  the mesh walls' contact search alone: {1e3 * mq['seconds']:.3f} ms over {mq['beads']} beads "
              f"({mq['contacts']} touching a face), {mq['share_of_step']:.1%} of the step")


def _time_mesh_query(sim, seconds_per_step: float) -> dict:
    """The mesh walls' contact search (every mesh, every bead alive) timed alone, best of 7, and as a
    share of a step of the same state. It leaves out the forces from the contacts found and their
    springs, and it includes the copies of the points in and the contacts out, which a step does not
    make."""
    s = sim.read()
    alive = s["alive"]
    pts = s["position"][alive]
    rad = sim.model.particles.radius[alive]
    walls = sim.mesh_walls
    for w in walls:
        w.query(pts, rad)                     # compile
    best, touching = float("inf"), 0
    for _ in range(7):
        t1 = time.perf_counter()
        outs = [w.query(pts, rad) for w in walls]
        best = min(best, time.perf_counter() - t1)
        touching = int(sum((o["count"] > 0).sum() for o in outs))
    return dict(seconds=best, beads=int(alive.sum()), contacts=touching, meshes=len(walls),
                share_of_step=best / seconds_per_step)


def _run_definition(path: str):
    """(values, seed, checkpoint slot) of a canister run file."""
    from taichi_dem.io.runfile import latest_checkpoint, open_run

    with open_run(path) as f:
        if f.attrs.get("scene") not in ("canister", b"canister"):
            raise SystemExit(f"canister_cost: {path} is not a canister run")
        values = json.loads(f.attrs["config"])
        slot, _ = latest_checkpoint(f)
        if slot is None:
            raise SystemExit(f"canister_cost: {path} holds no complete checkpoint")
        return values, int(f.attrs["seed"]), slot


def _restore(sim, path, slot, steps, rounds, profile) -> dict:
    """Put the run file's checkpoint into ``sim``, time ``rounds`` x ``steps`` steps of it (the
    median), and with ``profile`` each phase of a step. The beads it loses meanwhile pour as in the run."""
    from taichi_dem.io.checkpoint import restore_checkpoint
    from taichi_dem.io.runfile import open_run

    with open_run(path) as f:
        restore_checkpoint(sim, f["checkpoint"][slot])
    alive = int(sim.read()["alive"].sum())
    step = sim.step_phases if profile else sim.step
    step(1)                                   # compile
    if profile:
        import taichi as ti
        ti.profiler.clear_kernel_profiler_info()
    rebuilds0, ts = sim.rebuilds, []
    for _ in range(rounds):
        t1 = time.perf_counter()
        step(steps)
        ts.append((time.perf_counter() - t1) / steps)
    out = dict(time=float(sim.time), alive=alive, seconds_per_step=float(np.median(ts)), rounds=ts,
               particle_steps_per_s=alive / float(np.median(ts)),
               rebuilds_per_step=(sim.rebuilds - rebuilds0) / (steps * rounds))
    if profile:
        from taichi_dem.engine.phases import kernel_seconds

        inside = kernel_seconds()
        spent = {k: inside[k] for k in ("pairs", "motion", "rebuild")}
        spent["host"] = max(0.0, sum(ts) * steps - sum(spent.values()))
        total = sum(spent.values())
        out["phases"] = {k: dict(us_per_step=1e6 * v / (steps * rounds), share=v / total) for k, v in spent.items()}
    return out


if __name__ == "__main__":
    sys.exit(main())
