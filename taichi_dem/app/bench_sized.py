"""``taichi-dem bench --n N`` and ``taichi-dem bench --scene S``: particle-steps per second of a bed
of N spheres, or of a scene's preset, for a set number of steps (the GPU benchmarks of
``benchmarks/gpu.sh``; the shared peers' bed stays plain ``taichi-dem bench``).

``--n N [--layers L]``: round(N^(1/3))^3 spheres of the ``bed``'s mean size (5 mm, one size; the peers' contact
law and time step) stacked on a simple cubic lattice 5.001 mm apart (0.2 um jitter), the bottom
layer just above the floor, in a square box one spacing wider: each sphere rests on the one below
within a few steps and touches or nearly touches its 6 neighbours, so the timed steps are those of
a packed bed, not of a falling cloud (JSON: ``mean_contacts`` per sphere, ``rms_speed``). A column
lands layer by layer (each one's 1 um gap closes after the one below has stopped): a cube of 1e6
spheres, 100 layers, is still landing after hundreds of steps. ``--layers L`` keeps the depth at L
layers and widens the bed instead (round(sqrt(N / L))^2 x L spheres), so that beds of every N land in
the same warm-up and their rates compare (``benchmarks/size_series.py``). A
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
NO_SHAKE = 1e6        # s: the bed scene shakes its floor after settle_time; a bench never gets there


def bed_values(scene, n: int, layers: int | None = None) -> dict:
    """The ``bed`` parameters of the packed cube of about n spheres (exactly round(n^(1/3))^3), or with
    ``layers``, of a square bed that many layers deep (round(sqrt(n / layers))^2 x layers spheres)."""
    if layers is None:
        side = nz = max(2, round(n ** (1.0 / 3.0)))
    else:
        side, nz = max(2, round(math.sqrt(n / layers))), int(layers)
    return scene.resolve("peers", {"n_x": side, "n_z": nz, "spacing": SPACING, "jitter": JITTER, "spread": 0.0,
                                   "box": (side + 1) * SPACING, "settle_time": NO_SHAKE, "shake_time": 0.0})


def run_bench_sized(n: int | None = None, scene_name: str | None = None, preset: str | None = None,
                    overrides: dict | None = None,
                    steps: int = 1000, warmup: int = 1000, arch: str = "cpu", precision: str = "f32",
                    threads: int | None = None, seed: int = 0, progress: bool = True, registry=None,
                    profile: bool = False, layers: int | None = None) -> dict:
    """Particle-steps/s of ``steps`` timed steps after ``warmup`` untimed ones (see the module)."""
    reg = as_registry(registry)
    if (n is None) == (scene_name is None):
        raise ValueError("give one of n and scene_name")
    rss0 = resident_bytes()
    runtime.init(arch=arch, precision=precision, threads=threads, kernel_profiler=profile)
    from ..engine.simulation import Simulation

    if n is not None:
        scene = reg.get("bed")
        values = bed_values(scene, n, layers)
        label = f"packed bed of {values['n_x'] ** 2 * values['n_z']} spheres ({values['n_z']} layers)"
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
    rss = resident_bytes()
    s = sim.read()
    alive = s["alive"].astype(bool)
    t_end = sim.time
    rate = model.particles.n * steps / wall
    return dict(label=label, scene=scene_name or "bed", preset=preset, n_particles=int(model.particles.n),
                layers=int(values["n_z"]) if n is not None else None,
                steps=steps, warmup=warmup, wall_time=wall, compile_time=compile_s, particle_steps_per_s=rate,
                arch=arch, precision=precision, threads=threads, persistent=sim.persistent,
                steps_per_launch=None if sim.persistent else sim.steps_per_launch, rebuilds=sim.rebuilds,
                neighbour_capacity=int(sim.nb.capacity), sim_time=t_end, mean_contacts=float(np.mean(s['contacts'][alive])),
                rms_speed=float(np.sqrt(np.mean((s['velocity'][alive] ** 2).sum(1)))),
                finite=bool(np.isfinite(s["position"]).all()), device=device_name(arch),
                phases=phases, **memory_use(rss0, rss, model.particles.n, sim))


def phase_table(spent: dict, steps: int) -> dict:
    """Per phase: seconds in all, microseconds per step, share of the whole (their sum)."""
    total = sum(spent.values()) or 1.0
    return {name: dict(seconds=s, us_per_step=1e6 * s / steps, share=s / total) for name, s in spent.items()}


def resident_bytes() -> int | None:
    """This process's resident memory now (bytes, Linux /proc/self/statm; None elsewhere)."""
    try:
        import os
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return None


def memory_use(rss0, rss, n: int, sim) -> dict:
    """The memory the bench took: the growth of the resident set from before Taichi started to the
    end of the timed steps (fields, Taichi's runtime and compiled kernels: on the CPU the fields
    live there), per particle; and the Simulation's fields alone, summed over their shapes."""
    fields = field_bytes(sim)
    grown = None if rss0 is None or rss is None else rss - rss0
    return dict(memory_bytes=grown, memory_bytes_per_particle=None if grown is None else grown / n,
                field_bytes=fields, field_bytes_per_particle=fields / n)


def field_bytes(obj, seen=None) -> int:
    """Bytes of the Taichi fields an object holds, its members' included (each field counted once)."""
    import taichi as ti

    seen = set() if seen is None else seen
    if id(obj) in seen:
        return 0
    seen.add(id(obj))
    if isinstance(obj, (ti.Field, ti.MatrixField)) and hasattr(obj, "shape"):
        k = 1
        if isinstance(obj, ti.MatrixField):
            k = obj.n * obj.m
        return int(np.prod(obj.shape)) * k * np.dtype(ti.lang.util.to_numpy_type(obj.dtype)).itemsize
    total = 0
    members = vars(obj).values() if hasattr(obj, "__dict__") and type(obj).__module__.startswith("taichi_dem") else ()
    for v in members:
        if isinstance(v, (list, tuple)):
            for u in v:
                total += field_bytes(u, seen)
        else:
            total += field_bytes(v, seen)
    return total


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
    if r.get("memory_bytes"):
        line += (f"\n  memory: {r['memory_bytes'] / 2**20:.0f} MiB resident growth "
                 f"({r['memory_bytes_per_particle']:.0f} B a particle), fields {r['field_bytes_per_particle']:.0f} B a particle")
    if r.get("phases"):
        line += "\n  launch path, per step: " + ", ".join(
            f"{name} {p['us_per_step']:.1f} us ({100 * p['share']:.0f} %)" for name, p in r["phases"].items())
    return line


def check_layers(n: int, layers: int | None) -> None:
    if layers is not None and not 1 <= layers <= n:
        raise ValueError(f"--layers must be between 1 and --n ({n}), got {layers}")


def check_n(n: int) -> None:
    if n < 8:
        raise ValueError(f"--n must be >= 8 spheres, got {n}")
    if n > 50_000_000:
        raise ValueError(f"--n {n}: over 5e7 spheres is beyond what a bench here is for")
    if not math.isfinite(n):
        raise ValueError("--n must be a number of spheres")
