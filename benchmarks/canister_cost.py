"""Cost of a step of the thesis canister (DosG11 by default) and the walls' share of it.

    python benchmarks/canister_cost.py [--preset DosG11] [--settle 0.3] [--steps 400] [--rounds 3] [--warmup 0.1]
        [--threads 2] [--no-coil-skip] [--set key=value ...] [--json]

Builds the preset, lets the fill fall for ``--settle`` simulated seconds with every wall, then times
``--steps`` steps from that state three ways, in ``--rounds`` interleaved rounds: with every wall
(mesh walls, the coil turning, planes, sink), without the coil, and without the mesh walls (planes
and sink only; the throat's beads then fall out of it). Prints the median particle-steps/s of each,
and the coil's and the meshes' share of a step (stepping only, after each variant's compile).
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
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)

    from taichi_dem import scenes
    from taichi_dem.engine import canister_walls
    if a.no_coil_skip:
        canister_walls.COIL_SKIP = False
    from taichi_dem.engine import Particles, Simulation, parse_set, runtime

    sc = scenes.get("canister")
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
               steps=a.steps, threads=a.threads, variants=rows,
               coil_share=1.0 - rows["no coil"]["seconds_per_step"] / full,
               mesh_share=1.0 - rows["no mesh walls"]["seconds_per_step"] / full)
    if a.json:
        print(json.dumps(out))
    else:
        print(f"canister {a.preset}: {parts.n} beads after {a.settle:g} s of falling (dt {sim.dt:.3g} s)")
        for name, r in rows.items():
            print(f"  {name:14s} {1e3 * r['seconds_per_step']:8.3f} ms/step  {r['particle_steps_per_s']:.3g} particle-steps/s")
        print(f"  coil's share of a step {out['coil_share']:.1%}, mesh walls' share {out['mesh_share']:.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
