"""Reading run files (format ``taichi-dem/1``, :mod:`.runfile`): :func:`open_run` opens one read-only,
also one a killed run left marked "open for writing"; :func:`read_run` and :func:`read_series` give its
contents as arrays, the series cut to the rows whose time is written; :func:`latest_checkpoint` finds
the newer whole checkpoint slot."""
from __future__ import annotations

import json
import os
import shutil
import warnings

import h5py

from .checkpoint import checkpoint_info
from .superblock import clear_open_mark, is_marked_open


class OpenForWriteWarning(UserWarning):
    """A run file opened although marked "open for writing" (a run still writing it, or killed)."""


def open_run(path: str) -> h5py.File:
    """Open a run file read-only, also one left "open for writing" by a killed run: by SWMR read,
    else through a private copy with that mark cleared (the file itself is not touched); such a file
    is reported by an :class:`OpenForWriteWarning`. An OSError names ``path``, never the private copy."""
    from .faults import DamagedRunFile, cut_damage, writers_of

    cut = cut_damage(path)
    if cut and not writers_of(path):     # never an HDF5 read past the end: a SWMR reader retries for minutes
        raise DamagedRunFile(path, f"{cut}; 'taichi-dem repair {path}' keeps what reads")
    try:
        return h5py.File(path, "r")
    except FileNotFoundError:
        raise
    except OSError as e:
        if not h5py.is_hdf5(path):
            raise OSError(f"{path} is not an HDF5 file (run files are written by `taichi-dem run`)") from None
        if not is_marked_open(path):
            raise OSError(f"{path}: {e}") from None
    warnings.warn(f"{path} is marked open for writing (by a run still writing it, or one killed): other tools refuse "
                  f"it; after the run, 'taichi-dem repair {path}' clears the mark", OpenForWriteWarning, stacklevel=2)
    try:
        return h5py.File(path, "r", swmr=True)
    except OSError:
        pass
    import tempfile

    fd, tmp = tempfile.mkstemp(suffix=".h5")
    os.close(fd)
    try:
        shutil.copyfile(path, tmp)
        clear_open_mark(tmp)
        return h5py.File(tmp, "r")   # the open file outlives its name (POSIX)
    except OSError as e:
        raise OSError(f"{path}: {str(e).replace(tmp, path)}") from None
    finally:
        os.unlink(tmp)


def read_run(path: str) -> dict:
    """The whole run file as NumPy arrays and decoded attributes (small files, analysis, tests)."""
    with open_run(path) as f:
        out = {"attrs": {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}}
        out["config"] = json.loads(out["attrs"]["config"])
        for g in ("particles", "frames"):
            out[g] = {k: f[g][k][()] for k in f[g]} if g in f else {}
        out["series"] = read_series(f)
    return out


def read_series(f, names=None) -> dict:
    """The series of an open run file as arrays, each cut to the length of ``time``: a row counts once
    its time is written (a run killed between the two flushes of a commit leaves values beyond it)."""
    g = f.get("series")
    if g is None or "time" not in g:
        return {}
    n = g["time"].shape[0]
    return {k: g[k][:n] for k in (g if names is None else names) if k in g}


def latest_checkpoint(f):
    """(slot name, {"step_count", "time"}) of the newest complete checkpoint of an open run file,
    or (None, None)."""
    best = (None, None)
    g = f.get("checkpoint")
    for k in (g or {}):
        if k in ("0", "1"):
            info = checkpoint_info(g[k])
            if info is not None and (best[1] is None or info["step_count"] > best[1]["step_count"]):
                best = (k, info)
    return best
