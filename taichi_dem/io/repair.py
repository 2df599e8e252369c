"""``taichi-dem repair``: a run file left by a killed run (or damaged) made whole for every reader.

The open-for-write mark is cleared (:mod:`.superblock`), unfinished frames and series rows are
dropped, every dataset is read back; a damaged file is salvaged (:mod:`.salvage`)."""
from __future__ import annotations

import contextlib
import os
import shutil

import h5py
import numpy as np

from .runfile import LIBVER, RESERVE, frame_bytes, latest_checkpoint
from .superblock import clear_open_mark, is_marked_open


def repair(path: str) -> dict:
    """Make a run file left by a killed run whole for every reader, on a copy that then replaces it:
    clear the "open for writing" mark (as ``h5clear -s``: h5py has no call for it, the superblock is
    rewritten with its checksum), drop a frame or series row whose time was never written (the
    time is written last, in its own flush) and frames after the first whose time is not finite and
    increasing, check that every dataset of the result reads. Returns what it did and kept: cleared, frames,
    dropped_frames, time (first, last), series_rows, dropped_series_rows, checkpoint ({step_count,
    time} or None), damaged (None, or what is damaged).

    A damaged file (cut short, or a part that does not read) is salvaged instead
    (:mod:`.salvage`): what reads is copied into a new RUN.h5, the original kept as RUN.h5.damaged
    (``original``; ``problems`` lists what was lost). Only for a file no run is writing any more."""
    from .faults import cut_damage
    from .salvage import READ_ERRORS, readable_copy, salvage

    tmp = path + ".repair.tmp"
    damaged = cut_damage(path)
    cleared = is_marked_open(path)
    try:
        if damaged is None:
            shutil.copyfile(path, tmp)
            try:
                out = _repair_plain(tmp, cleared)
            except READ_ERRORS as e:
                damaged = f"a part does not read ({str(e).splitlines()[0] if str(e) else type(e).__name__})"
        if damaged is not None:
            readable_copy(path, tmp)
            if is_marked_open(tmp):
                clear_open_mark(tmp)
            saved = tmp + ".salvage"
            try:
                r = salvage(tmp, saved)
            except BaseException:
                with contextlib.suppress(OSError):
                    os.unlink(saved)
                raise
            os.unlink(tmp)
            tmp = saved
            out = dict(cleared=cleared, frames=r["frames"], dropped_frames=r["frames_listed"] - r["frames"],
                       time=r["time"], series_rows=r["series_rows"], dropped_series_rows=0,
                       checkpoint=r["checkpoint"], problems=r["problems"], original=path + ".damaged")
            if damaged.startswith("a part") and r["problems"]:
                damaged = f"{len(r['problems'])} parts do not read, the first {r['problems'][0]}"
            if cleared and damaged.startswith("cut") and not r["problems"] and tail_only(path, tmp):
                out.update(damaged=None, original=None, unwritten_end=damaged)   # a run stopped mid-write
            else:
                os.replace(path, path + ".damaged")
                out["damaged"] = damaged
        else:
            out["damaged"] = None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    os.replace(tmp, path)
    return out


def read_whole(name, obj):
    """visititems callback reading a dataset whole (None: go on visiting)."""
    if isinstance(obj, h5py.Dataset):
        obj[()]


def tail_only(path: str, salvaged: str) -> bool:
    """Whether a file cut short lacks no more than a run's last flushes: the end a run stopped by a
    full disk could not write (a reserve's worth and two frames), not a cut copy's."""
    from .faults import superblock_eof

    with h5py.File(salvaged, "r") as f:
        n = int(f["particles/mass"].shape[0]) if "particles/mass" in f else 0
    return superblock_eof(path) - os.path.getsize(path) <= RESERVE + 2 * frame_bytes(n, "f64")


def _repair_plain(tmp: str, cleared: bool) -> dict:
    """The repair of an undamaged file, in place on the copy ``tmp``; every dataset is read back."""
    if cleared:
        clear_open_mark(tmp)
    with h5py.File(tmp, "a", libver=LIBVER) as f:
        out = dict(cleared=cleared, **_trim(f))
        out["checkpoint"] = latest_checkpoint(f)[1]
    with h5py.File(tmp, "r") as f:
        f.visititems(read_whole)
    return out


def _trim(f) -> dict:
    """Cut /frames and /series to the rows whose time is there and in order (see :func:`repair`)."""
    out = {}
    for gname, key in (("frames", "frames"), ("series", "series_rows")):
        g = f.get(gname)
        if g is None or "time" not in g:
            out[key], out["dropped_" + key] = 0, 0
            continue
        t = g["time"][()]
        ok = np.isfinite(t) & np.concatenate([[True], np.diff(t) > 0])
        keep = int(np.argmin(ok)) if not ok.all() else len(t)
        longest = max([ds.shape[0] for ds in g.values()] + [0])
        for ds in g.values():
            if ds.shape[0] > keep:
                ds.resize(keep, axis=0)
        out[key], out["dropped_" + key] = keep, longest - keep
        if gname == "frames":
            out["time"] = [float(t[0]), float(t[keep - 1])] if keep else None
    return out
