"""``taichi-dem bench``: the shared ``bed`` benchmark for the same steps as ../shared/peers/run_peers.sh.

Whole-run particle-steps per second = N (settle + shake) / wall time of the stepping (compile
excluded, reported separately), plus the physics the peers agree on (kinetic energy at 0.1,
0.2 and 0.4 s, settled bed top, packing fraction). A bench that ends while spheres are still in free
fall (too few steps: they touch nothing, so each step is cheap) says so on stderr and in its JSON
(``settled`` false, ``still_falling_fraction``, ``landing_time``).
"""
from __future__ import annotations

import json
import math
import sys
import time

import numpy as np

from taichi_dem.analysis.settling import free_fall_fraction, landing_time

from ..engine import runtime
from .registry import as_registry


def chunks(start: int, total: int, stops, chunk: int = 1000):
    """Step counts from step ``start`` to ``total``: at most ``chunk`` each, and ending exactly at every
    step in ``stops`` on the way (the probes are read there, not at the nearest chunk end)."""
    done = start
    while done < total:
        n = min([chunk, total - done] + [k - done for k in stops if k > done])
        yield n
        done += n


def run_bench(settle: int = 20000, shake: int = 20000, arch: str = "cpu", precision: str = "f32",
              threads: int | None = None, steps_per_launch: int | None = None, seed: int = 0,
              rod_feature: bool = False, progress: bool = True, registry=None) -> dict:
    runtime.init(arch=arch, precision=precision, threads=threads)
    from ..engine.simulation import Simulation

    scene = as_registry(registry).get("bed")
    dt = 1e-5
    values = scene.resolve("peers", {"settle_time": settle * dt, "shake_time": shake * dt, "dt": dt})
    model = scene.build(values, np.random.default_rng(seed))
    t0 = time.perf_counter()
    # --steps-per-launch asks for the launch path (one launch per steps_per_launch steps)
    sim = Simulation(model, steps_per_launch=steps_per_launch, force_rod_code=rod_feature,
                     persistent=None if steps_per_launch is None else False)
    sim.step(sim.steps_per_launch)
    compile_s = time.perf_counter() - t0
    probes = {}
    done = sim.steps_per_launch
    total = settle + shake
    t1 = time.perf_counter()
    chunk = 1000
    last_print = t1
    probe_steps = {int(round(tp / dt)): tp for tp in (0.1, 0.2, 0.4)}   # the peers' probes, taken exactly then
    for n in chunks(done, total, probe_steps, chunk):
        sim.step(n)
        done += n
        if sim.step_count in probe_steps:
            e = sim.energies()
            probes[probe_steps[sim.step_count]] = e["kinetic"] + e["rotational"]
        if progress and time.perf_counter() - last_print > 5:
            last_print = time.perf_counter()
            w = last_print - t1
            print(f"  bench: {done}/{total} steps, {model.particles.n * (done - sim.steps_per_launch) / w:.3g} "
                  "particle-steps/s", file=sys.stderr, flush=True)
    wall = time.perf_counter() - t1
    s = sim.read()
    z = s["position"][:, 2] + model.particles.radius
    out = dict(particle_steps_per_s=model.particles.n * (total - sim.steps_per_launch) / wall,
               n_particles=model.particles.n, steps=total, settle=settle, shake=shake, wall_time=wall,
               compile_time=compile_s, arch=arch, precision=precision, threads=threads,
               steps_per_launch=None if sim.persistent else sim.steps_per_launch,
               persistent=sim.persistent, workers=sim.workers, rebuilds=sim.rebuilds, rod_feature=rod_feature,
               bed_top_max=float(z.max()), bed_top_p99=float(np.percentile(z, 99)))
    for tp, e in probes.items():
        out[f"kinetic_energy_at_{tp:g}s"] = e
    out["kinetic_energy_final"] = sim.energies()["kinetic"]
    # measured while the bed still fell? spheres that touched nothing yet cost no contact work
    falling = free_fall_fraction(s["velocity"][:, 2], total * dt, g=9.81)
    out.update(still_falling_fraction=falling, settled=falling <= 0.01,
               landing_time=landing_time(float(model.particles.position[:, 2].max())))
    if not out["settled"]:
        print(f"taichi-dem: warning: bench ended at t = {total * dt:.3g} s with {100 * falling:.0f} % of the spheres "
              f"still in free fall (they touched nothing yet): the rate is not the settled bed's; the top layer "
              f"lands by {out['landing_time']:.2f} s: give --settle and --shake >= "
              f"{math.ceil(out['landing_time'] / dt):.0f} steps together", file=sys.stderr)
    return out


def main_json(**kw) -> str:
    return json.dumps(run_bench(**kw))
