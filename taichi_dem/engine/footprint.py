"""The memory a run will take, estimated from the model before any Taichi field exists (docs/faults.md).

Counted: the particle state (``state.py``: 48 floats and 3 ints a particle), the wall springs
(``wall_xi``, one slot per wall and shaft end), the neighbour store at its first capacity
(``cells.py``: two lists of indices, reverse slots and tangential springs, and the pair results),
the cell grid, and on the host the frame and checkpoint read-outs on their way to the file. What
the estimate leaves out (Taichi's runtime, compiled kernels, a neighbour store grown later, which
for a moment exists twice) is why :func:`check_fits` keeps a margin. On the CPU the fields live in
host memory; on a GPU on the device, with the read-outs in host memory.

:func:`available` reads the host's ``MemAvailable`` (``/proc/meminfo``) and, for CUDA, the device's
free memory from ``nvidia-smi`` where it answers (None where nothing tells).
"""
from __future__ import annotations

import math
import shutil
import subprocess

import numpy as np

MESH_SLOTS = 4          # wall-spring slots per mesh wall (walls/mesh.py K; no Taichi import here)
MARGIN = 1.25           # estimate x MARGIN must fit: what the estimate leaves out


def first_capacity(radius, bounding_radius, has_rods: bool) -> int:
    """Neighbour slots per particle a Simulation starts with (as ``Simulation._guess_capacity``)."""
    if not has_rods:
        ratio = float(np.max(radius) / np.min(radius))
        return int(min(96, 16 + 16 * (ratio - 1.0) ** 2))
    ratio = float(np.max(np.asarray(bounding_radius) / np.asarray(radius)))
    return int(min(256, 16 + 12 * ratio ** 2))


def per_particle(real: int, capacity: int, wall_slots: int, rods: bool = False) -> dict:
    """Bytes a particle takes, by part (real: 4 or 8 bytes a float)."""
    return dict(particles=48 * real + 3 * 4 + 2 * real + 8 + 6 * real,      # state, bound_r, removed_at, read-out
                wall_springs=3 * real * max(1, wall_slots) + 4 * real,       # wall_xi, mesh_slot_normal, wall_slack
                neighbour_slots=capacity * (2 * 2 * 4 + 2 * 3 * real + 8 * real) + 4 * 4 + 6 * real,
                frames=2 * (13 * real + 1) + 8 * 4)                           # read-out + file buffers


def estimate(n: int, *, precision: str = "f32", capacity: int = 16, wall_slots: int = 6, cells: int = 0,
             arch: str = "cpu") -> dict:
    """{parts: {name: bytes}, fields, host, device, total, n, capacity} for n particles."""
    real = 8 if precision == "f64" else 4
    parts = {k: n * v for k, v in per_particle(real, capacity, wall_slots).items()}
    parts["cell_grid"] = 12 * cells + 8 * n
    host_only = parts["frames"] + parts["particles"] // 2     # checkpoint: one field at a time, and the model's arrays
    fields = sum(v for k, v in parts.items() if k != "frames")
    out = dict(parts=parts, n=int(n), capacity=int(capacity), fields=fields, arch=arch)
    if arch == "cpu":
        out.update(host=fields + host_only, device=0)
    else:
        out.update(host=host_only, device=fields)
    out["total"] = fields + host_only
    return out


def of_model(model, precision: str = "f32", arch: str = "cpu") -> dict:
    """:func:`estimate` for a built :class:`~taichi_dem.engine.model.Model` (NumPy only, no Taichi)."""
    p = model.particles
    rods = bool(model.has_rods)
    br = np.asarray(p.bounding_radius, float)
    cap = model.neighbour_capacity or first_capacity(p.radius, br, rods)
    ends = 2 if rods else 1
    walls = len(model.planes) + (1 if model.cylinder is not None else 0)
    slots = walls * ends + len(model.coils) + MESH_SLOTS * len(model.meshes)
    skin = float(model.skin if model.skin is not None else 0.4 * float(np.mean(br)))
    cell = 2 * float(br.max()) + skin
    if model.domain is not None:
        lo, hi = (np.asarray(v, float) for v in model.domain)
    else:
        x = np.asarray(p.position, float)
        lo, hi = x.min(axis=0) - cell, x.max(axis=0) + cell
    span = np.array(hi, float) - np.array(lo, float)
    for k in range(2):
        if model.periodic[k] is not None:
            span[k] = float(model.periodic[k])
    cells = math.prod(max(1, int(math.floor(s / cell))) for s in span)
    return estimate(p.n, precision=precision, capacity=cap, wall_slots=slots, cells=cells, arch=arch)


def host_available() -> int | None:
    """MemAvailable of /proc/meminfo in bytes (None where there is none)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def device_available(arch: str) -> int | None:
    """Free memory of the first CUDA device in bytes, from nvidia-smi (None: unknown, or not CUDA)."""
    if arch != "cuda" or shutil.which("nvidia-smi") is None:
        return None
    try:
        r = subprocess.run(["nvidia-smi", "--query-gpu=memory.free", "--format=csv,noheader,nounits"],
                           capture_output=True, text=True, timeout=10)
        return int(r.stdout.split()[0]) * 1024 ** 2 if r.returncode == 0 else None
    except (OSError, ValueError, IndexError, subprocess.SubprocessError):
        return None


def available(arch: str = "cpu") -> dict:
    """{"host": bytes or None, "device": bytes or None}."""
    return dict(host=host_available(), device=device_available(arch))


def size(b: float) -> str:
    """Bytes as a short text: 512 B, 3.1 MiB, 74.5 GiB."""
    for unit, k in (("TiB", 2 ** 40), ("GiB", 2 ** 30), ("MiB", 2 ** 20), ("KiB", 2 ** 10)):
        if b >= k:
            return f"{b / k:.3g} {unit}"
    return f"{int(b)} B"


def describe(est: dict) -> str:
    """One line: the total and its largest parts."""
    parts = sorted(est["parts"].items(), key=lambda kv: -kv[1])
    what = ", ".join(f"{k.replace('_', ' ')} {size(v)}" for k, v in parts if v > 0)
    where = "" if est["arch"] == "cpu" else f" ({size(est['device'])} on the device)"
    return (f"about {size(est['total'])}{where} for {est['n']} particles with {est['capacity']} neighbour slots "
            f"each ({what})")


def refusal(est: dict, avail: dict) -> str | None:
    """The reason the run will not fit, in one line, or None (also None where nothing is known)."""
    if est["arch"] != "cpu" and avail.get("device") is not None and est["device"] * MARGIN > avail["device"]:
        return (f"the run needs {describe(est)}; the {est['arch']} device has {size(avail['device'])} free "
                f"(fewer particles, or --arch cpu)")
    if avail.get("host") is not None and est["host"] * MARGIN > avail["host"]:
        return f"the run needs {describe(est)}; this machine has {size(avail['host'])} available (MemAvailable)"
    return None

