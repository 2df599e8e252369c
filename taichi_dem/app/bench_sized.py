"""``taichi-dem bench --n N`` and ``taichi-dem bench --scene S``: particle-steps per second of a bed
of N spheres, or of a scene's preset, for a set number of steps (the GPU benchmarks of
``benchmarks/gpu.sh``; the shared peers' bed stays plain ``taichi-dem bench``).

``--n N``: round(N^(1/3))^3 spheres of the ``bed``'s mean size (5 mm, one size; the peers' contact
law and time step) stacked on a simple cubic lattice 5.001 mm apart (0.2 um jitter), the bottom
layer just above the floor, in a square box one spacing wider: each sphere rests on the one below
within a few steps and touches or nearly touches its 6 neighbours, so the timed steps are those of
a packed bed, not of a falling cloud (JSON: ``mean_contacts`` per sphere, ``rms_speed``). A
looser lattice would fall and touch nothing, and the body-centred one collapses at mu = 0.5 (its
contact normals lie 54.7 deg off vertical: it needs mu >= 0.71). The floor does not shake.

``--scene S [--preset P] [--set KEY=VALUE ...]``: the scene as built by ``taichi-dem run`` (default
preset ``quick``).

Both: the first launch (compile) is timed apart; then ``--warmup`` steps, then ``--steps`` timed.

``--profile``: the steps run on the launch path with each phase of a step in a kernel of its own
(:mod:`taichi_dem.engine.phases`: the same per-particle code, the same trajectory), timed by Taichi's
kernel profiler, and the JSON gains ``phases``: seconds, microseconds per step and share of the pair
pass, the motion pass (walls included) and the neighbour rebuilds (time inside those kernels), and
the host's rest (the wall time less those: launches, flag reads, Python). Its rate is the launch
path's (two launches a step); the plain bench's is the persistent kernel's on the CPU, which runs
the same kernels' code without the launches.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

from ..engine import runtime
from .registry import as_registry

SPACING = 0.005001    # m, lattice spacing of --n (spheres of 5 mm)
JITTER = 2e-7         # m


def bed_values(scene, n: int) -> dict:
    """The ``bed`` parameters of the packed cube of about n spheres (exactly round(n^(1/3))^3)."""
    side = max(2, round(n ** (1.0 / 3.0)))
    return scene.resolve("peers", {"n_x": side, "n_z": side, "spacing": SPACING, "jitter": JITTER, "spread": 0.0,
                                   "box": (side + 1) * SPACING, "settle_time": 1.0, "shake_time": 0.0})


def run_bench_sized(n: int | None = None, scene_name: str | None = None, preset: str | None = None,
                    overrides: dict | None = None,
                    steps: int = 1000, warmup: int = 1000, arch: str = "cpu", precision: str = "f32",
                    threads: int | None = None, seed: int = 0, progress: bool = True, registry=None,
                    profile: bool = False) -> dict:
    """Particle-steps/s of ``steps`` timed steps after ``warmup`` untimed ones (see the module)."""
    reg = as_registry(registry)
    if (n is None) == (scene_name is None):
        raise ValueError("give one of n and scene_name")
    runtime.init(arch=arch, precision=precision, threads=threads, kernel_profiler=profile)
    from ..engine.simulation import Simulation

    if n is not None:
        scene = reg.get("bed")
        values = bed_values(scene, n)
        label = f"packed bed of {values['n_x'] ** 3} spheres"
    else:
        scene = reg.get(scene_name)
        preset = preset or ("quick" if "quick" in scene.presets else None)
        values = scene.resolve(preset, dict(overrides or {}))
        label = f"{scene_name} ({preset or 'defaults'})"
    rng = np.random.default_rng(seed)
    model = scene.build(values, rng)
    if n is not None:   # the bottom layer just above the floor: no fall before the first contacts
        p = model.particles
        p.position[:, 2] -= float((p.position[:, 2] - p.radius).min()) - 1e-6
    t0 = time.perf_counter()
    if profile:
        sim = Simulation(model, steps_per_launch=1, persistent=False)
        step = sim.step_phases
    else:
        sim = Simulation(model)
        step = sim.step
    step(1)
    compile_s = time.perf_counter() - t0
    step(max(0, warmup - 1))
    runtime_sync()
    if profile:
        import taichi as ti
        ti.profiler.clear_kernel_profiler_info()
    t1 = time.perf_counter()
    done, last = 0, t1
    while done < steps:
        k = min(steps - done, 200)
        step(k)
        done += k
        if progress and time.perf_counter() - last > 5:
            last = time.perf_counter()
            print(f"  bench: {done}/{steps} steps, {model.particles.n * done / (last - t1):.3g} particle-steps/s",
                  file=sys.stderr, flush=True)
    runtime_sync()
    wall = time.perf_counter() - t1
    phases = None
    if profile:
        from ..engine.phases import kernel_seconds
        inside = kernel_seconds()
        spent = {name: inside[name] for name in ("pairs", "motion", "rebuild")}
        spent["host"] = max(0.0, wall - sum(spent.values()))      # launches, flag reads, Python
        phases = phase_table(spent, steps)
    s = sim.read()
    alive = s["alive"].astype(bool)
    t_end = sim.time
    rate = model.particles.n * steps / wall
    return dict(label=label, scene=scene_name or "bed", preset=preset, n_particles=int(model.particles.n),
                steps=steps, warmup=warmup, wall_time=wall, compile_time=compile_s, particle_steps_per_s=rate,
                arch=arch, precision=precision, threads=threads, persistent=sim.persistent,
                steps_per_launch=None if sim.persistent else sim.steps_per_launch, rebuilds=sim.rebuilds,
                neighbour_capacity=int(sim.nb.capacity), sim_time=t_end, mean_contacts=float(np.mean(s['contacts'][alive])),
                rms_speed=float(np.sqrt(np.mean((s['velocity'][alive] ** 2).sum(1)))),
                finite=bool(np.isfinite(s["position"]).all()), device=device_name(arch),
                phases=phases)


def phase_table(spent: dict, steps: int) -> dict:
    """Per phase: seconds in all, microseconds per step, share of the whole (their sum)."""
    total = sum(spent.values()) or 1.0
    return {name: dict(seconds=s, us_per_step=1e6 * s / steps, share=s / total) for name, s in spent.items()}


def runtime_sync():
    import taichi as ti
    ti.sync()


def device_name(arch: str) -> str:
    """What ran it: the CPU model, or the GPU's name where the backend tells (best effort)."""
    if arch == "cpu":
        try:
            with open("/proc/cpuinfo") as f:
                for line in f:
                    if line.startswith("model name"):
                        return line.split(":", 1)[1].strip()
        except OSError:
            pass
        return "cpu"
    if arch == "cuda":
        try:
            import subprocess
            r = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"], capture_output=True,
                               text=True, timeout=20)
            if r.returncode == 0 and r.stdout.strip():
                return r.stdout.strip().splitlines()[0]
        except (OSError, subprocess.SubprocessError):
            pass
    return arch


def describe(r: dict) -> str:
    line = (f"{r['label']}: {r['n_particles']} particles, {r['steps']} steps in {r['wall_time']:.2f} s "
            f"(+ {r['compile_time']:.1f} s compile; {r['mean_contacts']:.2f} contacts per particle) -> {r['particle_steps_per_s']:.3g} particle-steps/s "
            f"({r['arch']}, {r['precision']}, {r['device']})")
    if r.get("phases"):
        line += "\n  launch path, per step: " + ", ".join(
            f"{name} {p['us_per_step']:.1f} us ({100 * p['share']:.0f} %)" for name, p in r["phases"].items())
    return line


def check_n(n: int) -> None:
    if n < 8:
        raise ValueError(f"--n must be >= 8 spheres, got {n}")
    if n > 50_000_000:
        raise ValueError(f"--n {n}: over 5e7 spheres is beyond what a bench here is for")
    if not math.isfinite(n):
        raise ValueError("--n must be a number of spheres")
