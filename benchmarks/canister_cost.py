"""Cost of a step of the thesis canister (DosG11 by default) and the walls' share of it.

    python benchmarks/canister_cost.py [--preset DosG11] [--settle 0.3] [--steps 400] [--threads 2]
        [--set key=value ...] [--json]

Builds the preset, lets the fill fall for ``--settle`` simulated seconds with every wall, then times
``--steps`` steps from that state three ways: with every wall (mesh walls, the coil turning, planes,
sink), without the coil, and without the mesh walls (planes and sink only). Prints particle-steps/s
of each, and the coil's and the meshes' share of a step (whole process of each variant excluded:
stepping only, after its compile).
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
    ap.add_argument("--steps", type=int, default=400, help="steps timed per variant")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)

    from taichi_dem import scenes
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
    rows = {}
    for name, change in variants.items():
        m = dataclasses.replace(model, particles=parts, **change)
        v = Simulation(m)
        v.step(1)                                   # compile
        t1 = time.perf_counter()
        v.step(a.steps)
        wall = time.perf_counter() - t1
        rows[name] = dict(seconds_per_step=wall / a.steps, particle_steps_per_s=parts.n * a.steps / wall)
    full = rows["all walls"]["seconds_per_step"]
    out = dict(preset=a.preset, n_particles=int(parts.n), dt=sim.dt, settle_s=a.settle, settle_wall_s=fall,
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
