"""Checks before a run allocates or compiles anything (docs/faults.md): memory, disk space, the output.

- :func:`build_model`: the scene's model, refused in one line (ParameterError) where the memory it
  needs (:mod:`taichi_dem.engine.footprint`) exceeds what the machine has: first from the scene's
  ``count(values)`` where it has one (before a single array exists), then from the built model; a
  ``MemoryError`` of the build itself is told in one line too.
- :func:`warn_disk`: a warning on stderr where the run file will not fit in the free space.
- :func:`check_output`: a folder that takes no new file, a file another process writes: one line.
"""
from __future__ import annotations

import math
import os
import shutil
import sys

from ..engine import footprint
from ..engine.params import ParameterError
from ..io.faults import BusyRunFile, check_not_busy, check_writable_dir
from ..io.runfile import RESERVE, OutputExistsError, frame_bytes


def _refuse(scene_name: str, est: dict, arch: str):
    why = footprint.refusal(est, footprint.available(arch))
    if why:
        raise ParameterError(f"{scene_name}: {why}")


def build_model(scene, values: dict, rng, precision: str, arch: str):
    """scene.build(values, rng), after and followed by the memory check; returns (model, estimate)."""
    count = getattr(scene, "count", None)
    if count is not None:
        n = int(count(values))
        _refuse(scene.name, footprint.estimate(n, precision=precision, arch=arch), arch)
    try:
        model = scene.build(values, rng)
    except MemoryError as e:
        host = footprint.host_available()
        have = f"; this machine has {footprint.size(host)} available" if host is not None else ""
        raise ParameterError(f"{scene.name}: building the scene ran out of memory ({str(e) or 'MemoryError'})"
                             f"{have}") from None
    model.validate()
    est = footprint.of_model(model, precision, arch)
    _refuse(scene.name, est, arch)
    return model, est


def file_estimate(model, est: dict, precision: str, frames: int, series_rows: int, checkpoints: bool = True) -> dict:
    """Upper bound of the run file's size (bytes; frames as written uncompressed): {total, frames, rest}."""
    n = model.particles.n
    fb = frame_bytes(n, precision)
    rest = 64 * n + 16 * 8 * series_rows + RESERVE + 2 * fb + 64 * 1024
    if checkpoints:
        rest += 2 * (est["fields"] + 16 * 1024)
    return dict(total=frames * fb + rest, frames=frames, frame_bytes=fb, rest=rest, n=n)


def warn_disk(out: str, model, est: dict, precision: str, duration: float, frames_every: float,
              series_every: float, new_file: bool = True) -> dict | None:
    """A warning on stderr when the run file (frames x particles x bytes, checkpoints) will not fit in
    the free space of its disk; returns the estimate (None where the free space is unknown)."""
    frames = int(math.floor(duration / frames_every + 1e-9)) + 2
    rows = int(math.floor(duration / series_every + 1e-9)) + 2
    fe = file_estimate(model, est, precision, frames, rows, checkpoints=new_file)
    d = os.path.dirname(os.path.abspath(out))
    while not os.path.isdir(d) and os.path.dirname(d) != d:
        d = os.path.dirname(d)
    try:
        free = shutil.disk_usage(d).free
    except OSError:
        return None
    try:
        import resource

        lim = resource.getrlimit(resource.RLIMIT_FSIZE)[0]     # ulimit -f: a file may not grow past it
        if lim != resource.RLIM_INFINITY:
            free = min(free, lim)
    except (ImportError, OSError, ValueError):
        pass
    fe["free"] = free
    if fe["total"] > free:
        print(f"taichi-dem: warning: {out} will need up to {footprint.size(fe['total'])} ({frames} frames x "
              f"{fe['n']} particles x {fe['frame_bytes'] / max(1, fe['n']):.0f} bytes, uncompressed, + "
              f"{footprint.size(fe['rest'])} of checkpoints and series) and its disk has {footprint.size(free)} "
              f"free (or allowed by ulimit -f): the run stops when the disk is full (exit 4), keeping what it wrote",
              file=sys.stderr)
    return fe


def check_output(out: str, resume: bool = False, overwrite: bool = False) -> None:
    """ParameterError in one line when the run cannot write ``out``: its folder takes no new file, or
    the file (resumed, or replaced with --overwrite) is open for writing in another process;
    :class:`OutputExistsError` when a new run's ``out`` exists and ``overwrite`` is not given."""
    if os.path.exists(out) and not (resume or overwrite):
        raise OutputExistsError(f"{out} exists; pass --overwrite to replace it")
    try:
        if os.path.exists(out) and (resume or overwrite):
            check_not_busy(out, "--resume" if resume else "--out")
        check_writable_dir(out)
    except (BusyRunFile, PermissionError) as e:
        raise ParameterError(str(e)) from None
