"""Checkpoints: the complete state of a :class:`~taichi_dem.engine.simulation.Simulation` in an HDF5 group.

What is saved is found, not listed: every Taichi field that is an attribute of the simulation
(``wall_xi``, ``flag``, contact tables, ...), of ``sim.state`` (double-buffered positions,
velocities, spins, shafts, the leapfrog ``vhalf`` and ``angmom``, quaternions, build
references, ``alive``, ...), of the neighbour store ``sim.nb`` (lists, reverse slots,
tangential springs ``xi``, counts) and of the cell grid ``sim.grid`` (less the scratch fields a
class names in ``SCRATCH``: pair results, cell counters); and every
plain ``int``/``float``/``bool`` attribute of those objects (time, step_count, time_origin,
rebuilds, nb_cur, buffer, capacity, ...). A field added to any of them later is saved too. The
scalars a class names in ``HOW_IT_RUNS`` (serial loops, the persistent kernel, workers: choices
of the backend) are saved but not restored, so a checkpoint resumes on another backend.

Layout of a checkpoint group::

    <group>/<part>/<field>      datasets, part in sim | state | nb | grid
    <group>/<part>/_scalars     JSON {name: value} as uint8 bytes
    <group>/config, rng_state   JSON as uint8 bytes (rng_state: numpy bit generator state)

Every dataset is chunked and resizable, and strings are stored as byte arrays, so that a group
written once can be rewritten in place later, also while the file is in SWMR mode (where no
object may be created). Restoring into a simulation built from the same configuration gives a
bit-identical state; a neighbour store of another capacity is recreated at the saved one.
"""
from __future__ import annotations

import importlib
import json

import numpy as np

# ``ti.lang.field`` is shadowed by the function ``ti.field``: import the module by name. Field is the
# base class of ScalarField and of MatrixField (ti.Vector.field / ti.Matrix.field) in Taichi 1.7.
_Field = importlib.import_module("taichi.lang.field").Field

PARTS = ("sim", "state", "nb", "grid")


def _is_field(x) -> bool:
    return isinstance(x, _Field)


def _objects(sim) -> dict:
    out = {"sim": sim, "state": sim.state, "nb": sim.nb}
    if getattr(sim, "grid", None) is not None:
        out["grid"] = sim.grid
    return out


def _fields(obj) -> dict:
    """The fields of obj that hold state: all but those it names in ``SCRATCH`` (rewritten before
    they are read in every step or rebuild, e.g. the per-step pair results)."""
    skip = getattr(type(obj), "SCRATCH", ())
    return {k: v for k, v in sorted(vars(obj).items()) if _is_field(v) and k not in skip}


def _scalars(obj) -> dict:
    return {k: v for k, v in sorted(vars(obj).items()) if type(v) in (int, float, bool)}


def _put(g, name: str, arr: np.ndarray):
    """Write arr as dataset ``name`` of g, resizing an existing one in place where possible."""
    arr = np.asarray(arr)
    shape = arr.shape if arr.ndim else (1,)
    arr = arr.reshape(shape)
    if name in g:
        ds = g[name]
        if ds.dtype == arr.dtype and ds.ndim == arr.ndim and ds.maxshape == (None,) * arr.ndim:
            if ds.shape != arr.shape:
                ds.resize(arr.shape)
            if arr.size:
                ds[...] = arr
            return
        del g[name]
    chunks = tuple(max(1, s) for s in shape)
    g.create_dataset(name, data=arr if arr.size else None, shape=shape, dtype=arr.dtype, maxshape=(None,) * len(shape),
                     chunks=chunks)


def put_json(g, name: str, obj):
    _put(g, name, np.frombuffer(json.dumps(obj, sort_keys=True, default=json_default).encode(), np.uint8).copy())


def get_json(g, name: str):
    return json.loads(bytes(g[name][()]).decode())


def json_default(o):
    """NumPy scalars and arrays for ``json.dumps(..., default=json_default)`` (the run file's attributes too)."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def save_checkpoint(sim, h5group, rng_state=None, config: dict | None = None, extra: dict | None = None):
    """Snapshot the complete state of ``sim`` into ``h5group`` (rewritten in place when it exists).

    rng_state: a ``numpy.random.Generator`` or its ``bit_generator.state`` dict (optional).
    config: the scene parameters (optional); extra: JSON-able runner state (schedule, ...)."""
    for part, obj in _objects(sim).items():
        g = h5group.require_group(part)
        for name, f in _fields(obj).items():
            _put(g, name, f.to_numpy())
        put_json(g, "_scalars", _scalars(obj))
    if rng_state is not None:
        if hasattr(rng_state, "bit_generator"):
            rng_state = rng_state.bit_generator.state
        put_json(h5group, "rng_state", rng_state)
    if config is not None:
        put_json(h5group, "config", config)
    put_json(h5group, "extra", extra or {})
    # last: a reader checks that the step count here matches the one in sim/_scalars
    put_json(h5group, "complete", {"step_count": int(sim.step_count), "time": float(sim.time)})


def checkpoint_info(h5group) -> dict | None:
    """{"step_count", "time"} of a complete checkpoint in ``h5group``, else None."""
    try:
        done = get_json(h5group, "complete")
        sc = get_json(h5group["sim"], "_scalars")
    except (KeyError, ValueError, OSError):
        return None
    return done if done["step_count"] == sc.get("step_count") else None


def restore_checkpoint(sim, h5group) -> dict:
    """Put the state saved in ``h5group`` back into ``sim`` (built from the same configuration).

    Returns {"rng_state", "config", "extra"} (None where not saved). A neighbour store of another
    capacity than the saved one is replaced by a new one of the saved capacity."""
    from ..engine.cells import NeighbourStore

    if "nb" in h5group:
        cap = int(get_json(h5group["nb"], "_scalars")["capacity"])
        if cap != sim.nb.capacity:
            sim.nb = NeighbourStore(sim.n, cap, sim.real)
    for part, obj in _objects(sim).items():
        if part not in h5group:
            continue
        g = h5group[part]
        fields = _fields(obj)
        for name, f in fields.items():
            if name not in g:
                raise KeyError(f"checkpoint has no {part}/{name} (written by another version?)")
            arr = g[name][()]
            if tuple(f.shape) == () and arr.shape == (1,) + tuple(arr.shape[1:]):
                arr = arr.reshape(arr.shape[1:])
            f.from_numpy(arr)
        keep = getattr(type(obj), "HOW_IT_RUNS", ())     # the backend's choices stay this process's
        for k, v in get_json(g, "_scalars").items():
            if k not in keep and hasattr(obj, k) and type(getattr(obj, k)) is type(v):
                setattr(obj, k, v)
    grid = getattr(sim, "grid", None)
    if grid is not None:
        grid.clear_counters()   # scratch that the sort expects at zero (an older version left it set)
    sim.nb.clear_sums()         # likewise the lower owners' sums of the pair pass (engine/persistent.py)
    sim.forget_wall_gaps()      # and the walls' skip: every particle looks at the walls (engine/motion.py)
    out = {}
    for name in ("rng_state", "config", "extra"):
        out[name] = get_json(h5group, name) if name in h5group else None
    return out
