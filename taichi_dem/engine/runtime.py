"""The one place that calls ``ti.init``.

The library never initialises Taichi on import. Call :func:`init` (the CLI and the
scene runner do) before building a :class:`taichi_dem.engine.simulation.Simulation`.
Calling it again with different options resets Taichi, which invalidates every
field created before.
"""
from __future__ import annotations

import contextlib
import functools
import os
import sys

import taichi as ti

from .params import ParameterError

ARCHS = {"cpu": "cpu", "cuda": "cuda", "vulkan": "vulkan", "metal": "metal"}
PRECISIONS = ("f32", "f64")

_current: dict | None = None
_noted: set = set()


class BackendUnavailable(ParameterError, RuntimeError):
    """The backend asked for is not on this machine (the CLI prints the one-line message, exit 2)."""


def cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def check_threads(threads, source: str = "--threads") -> tuple[int | None, str | None]:
    """(threads to use, note or None): None stays None (all cores); below 1 or not an integer raises
    ``ParameterError`` (a ValueError); more than :func:`cores` is capped there, with a note saying so
    (threads beyond the cores only wait on each other: 3x slower measured with 100 on 2 cores)."""
    if threads is None:
        return None, None
    try:
        n = int(threads)
        if n != float(threads):
            raise ValueError
    except (TypeError, ValueError):
        raise ParameterError(f"{source} {threads!r} must be a whole number of CPU threads >= 1") from None
    if n < 1:
        raise ParameterError(f"{source} {n} must be >= 1 (CPU threads; default: all {cores()} cores)")
    if n > cores():
        return cores(), f"{source} {n} is more than the {cores()} cores here: using {cores()}"
    return n, None


@functools.lru_cache(maxsize=None)
def _supported(arch: str) -> bool:
    if arch == "cpu":
        return True
    from taichi import _logging
    from taichi.lang.misc import is_arch_supported

    level = os.environ.get("TI_LOG_LEVEL") or "warn"
    _logging.set_logging_level("error")       # the probe's "libcuda.so lib not found" is our one line's job
    try:
        return bool(is_arch_supported(getattr(ti, ARCHS[arch])))
    finally:
        _logging.set_logging_level(level.lower())


def available_archs() -> list[str]:
    """The backends of :data:`ARCHS` that this Taichi build finds on this machine (cpu always)."""
    return [a for a in ARCHS if _supported(a)]


def check_arch(arch: str) -> None:
    """Raise :class:`BackendUnavailable` (one line naming the backends that exist) unless ``arch`` runs here."""
    if arch not in ARCHS:
        raise ParameterError(f"--arch {arch!r} is not one of {', '.join(ARCHS)}")
    if not _supported(arch):
        raise BackendUnavailable(f"--arch {arch}: no {arch} backend on this machine; available here: "
                                 f"{', '.join(available_archs())}")


def init(arch: str = "cpu", precision: str = "f32", threads: int | None = None,
         debug: bool = False, offline_cache: bool = True, random_seed: int = 0, fast_math: bool = True,
         kernel_profiler: bool = False) -> dict:
    """Initialise (or re-initialise) Taichi.

    arch: ``cpu`` (default), ``cuda``, ``vulkan`` or ``metal``.
    precision: ``f32`` (default) or ``f64`` for every float field and kernel.
    threads: CPU threads (default: all cores, or ``TAICHI_DEM_THREADS``).
    fast_math: False keeps IEEE evaluation order (no reassociation), so that the same formula gives
    the same bits in every kernel it is inlined into (tests comparing code paths bit for bit).
    kernel_profiler: Taichi times every kernel launch (``taichi-dem bench --profile``).
    Returns the options in force. Raises ``ValueError`` (``ParameterError``) on an unknown arch or
    precision and on threads < 1, and :class:`BackendUnavailable` (a ``RuntimeError`` too) when the
    backend is not available here, all before Taichi starts; threads above the core count are capped
    (a note on stderr). Taichi's start-up line goes to stderr: stdout is for results.
    """
    global _current
    if precision not in PRECISIONS:
        raise ParameterError(f"--precision {precision!r} is not one of f32, f64")
    check_arch(arch)
    if threads is None and os.environ.get("TAICHI_DEM_THREADS"):
        threads, note = check_threads(os.environ["TAICHI_DEM_THREADS"], "TAICHI_DEM_THREADS")
    else:
        threads, note = check_threads(threads)
    if note and note not in _noted:
        _noted.add(note)
        print(f"taichi-dem: note: {note}", file=sys.stderr)
    opts = dict(arch=arch, precision=precision, threads=threads, debug=debug,
                offline_cache=offline_cache, random_seed=random_seed, fast_math=fast_math,
                kernel_profiler=kernel_profiler)
    if _current == opts:
        return opts
    if _current is not None:
        ti.reset()
    kwargs = dict(
        arch=getattr(ti, ARCHS[arch]),
        default_fp=ti.f64 if precision == "f64" else ti.f32,
        default_ip=ti.i32,
        debug=debug,
        offline_cache=offline_cache,
        random_seed=random_seed,
        fast_math=fast_math,
        kernel_profiler=kernel_profiler,
        # Taichi's CFG pass (store forwarding across control flow) doubled the compile time of the
        # persistent step kernel (bed: 5.3 s -> 2.9 s without it, rods 8.8 s -> 4.0 s); LLVM's own
        # passes do that work: stepping was as fast or faster without it (bed, pouring: 1.9e7 vs
        # 2.0-2.2e7 particle-steps/s, same sitting)
        cfg_optimization=False,
    )
    if not os.environ.get("TI_LOG_LEVEL"):   # set by taichi_dem's import; a user's value wins (no warning)
        kwargs["log_level"] = ti.WARN
    if threads is not None and arch == "cpu":
        kwargs["cpu_max_num_threads"] = int(threads)
    sys.stdout.flush()
    with contextlib.redirect_stdout(sys.stderr):     # "[Taichi] Starting on arch=...": a plain print
        ti.init(**kwargs)
    got = ti.lang.impl.current_cfg().arch
    if arch != "cpu" and got != kwargs["arch"]:
        ti.reset()
        _current = None
        raise BackendUnavailable(f"--arch {arch}: the {arch} backend did not start on this machine; available "
                                 f"here: {', '.join(a for a in available_archs() if a != arch)}")
    _current = opts
    return opts


def current() -> dict | None:
    """The options of the live Taichi runtime, or None before :func:`init`."""
    return _current


def real_dtype():
    """The Taichi float type in force (f32 or f64)."""
    if _current is None:
        raise RuntimeError("taichi_dem.engine.runtime.init() has not been called")
    return ti.f64 if _current["precision"] == "f64" else ti.f32


def ensure(arch: str = "cpu", precision: str = "f32", **kw) -> dict:
    """Initialise with these options unless Taichi already runs with them."""
    if _current is not None and _current["arch"] == arch and _current["precision"] == precision:
        return _current
    return init(arch=arch, precision=precision, **kw)
