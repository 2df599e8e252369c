"""What can be read of a damaged run file, copied into a new one (docs/faults.md).

A file cut short (:func:`~.faults.cut_damage`) is first made as long as its superblock says, with
zeros, on a private copy: HDF5 refuses a file shorter than that, and the parts written before the
cut are then read as usual. Every attribute, group and dataset that reads is copied with its
creation properties (chunks, limits, compression), so that the copy is a run file like any other;
the frames and series are copied up to the first row that does not read (or whose time is not
finite and increasing), a checkpoint slot only whole. What could not be read is listed.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile

import h5py
import numpy as np

from .faults import DamagedRunFile, cut_damage, superblock_eof

READ_ERRORS = (OSError, KeyError, RuntimeError, ValueError, TypeError)


def readable_copy(path: str, dst: str) -> str | None:
    """Copy ``path`` to ``dst``, zero-extended where it is cut short; returns the cut's description or None."""
    shutil.copyfile(path, dst)
    cut = cut_damage(path)
    if cut:
        os.truncate(dst, superblock_eof(path))
    return cut


def _short(e: BaseException) -> str:
    text = str(e).splitlines()[0] if str(e) else type(e).__name__
    return text.split(" (")[0] if len(text) > 90 else text


def _like(dst, name: str, src, data: np.ndarray):
    kw = {}
    with contextlib.suppress(*READ_ERRORS):
        kw = dict(chunks=src.chunks, maxshape=src.maxshape, compression=src.compression,
                  compression_opts=src.compression_opts, shuffle=src.shuffle)
        if src.fillvalue is not None and src.dtype.kind == "f":
            kw["fillvalue"] = src.fillvalue
    if kw.get("chunks") is None:
        kw.pop("chunks", None)
        kw.pop("maxshape", None)
    if data.size == 0 and kw.get("chunks") is None:
        kw.update(chunks=True, maxshape=(None,) + data.shape[1:])
    dst.create_dataset(name, data=data, **kw)


def _copy_attrs(src, dst, where: str, problems: list):
    try:
        names = list(src.attrs)
    except READ_ERRORS as e:
        problems.append(f"the attributes of {where} ({_short(e)})")
        return
    for k in names:
        try:
            dst.attrs[k] = src.attrs[k]
        except READ_ERRORS as e:
            problems.append(f"attribute {where}{k} ({_short(e)})")


def _rows_readable(ds, limit: int) -> int:
    """How many leading rows of ds (up to limit) read; a whole read first, then row by row."""
    try:
        ds[:limit]
        return limit
    except READ_ERRORS:
        pass
    k = 0
    while k < limit:
        try:
            ds[k]
        except READ_ERRORS:
            break
        k += 1
    return k


def _copy_rows(src_g, dst_g, name: str, problems: list) -> tuple[int, int]:
    """/frames or /series up to the first row that does not read or whose time is out of order:
    (rows kept, rows the time dataset lists)."""
    try:
        t = src_g["time"][()]
    except READ_ERRORS as e:
        problems.append(f"/{name}/time ({_short(e)})")
        t = np.zeros(0)
    ok = np.isfinite(t) & np.concatenate([[True], np.diff(t) > 0]) if len(t) else np.zeros(0, bool)
    keep = len(t) if ok.all() else int(np.argmin(ok))
    dsets = {}
    try:
        names = list(src_g)
    except READ_ERRORS as e:
        problems.append(f"/{name} ({_short(e)})")
        names = []
    for k in names:
        try:
            ds = src_g[k]
            n = _rows_readable(ds, min(keep, ds.shape[0]))
        except READ_ERRORS as e:
            problems.append(f"/{name}/{k} ({_short(e)})")
            continue
        if n < keep:
            problems.append(f"/{name}/{k} from row {n} on")
        dsets[k] = ds
        keep = min(keep, n) if name == "frames" or k == "time" else keep
    for k, ds in dsets.items():
        rows = min(keep, ds.shape[0])
        data = ds[:rows]
        if name == "series" and rows < keep:         # a series that ends early: NaN after its end
            pad = np.full((keep - rows,) + data.shape[1:], np.nan)
            data = np.concatenate([data.astype(float), pad])
        _like(dst_g, k, ds, data)
    return keep, len(t)


def _copy_tree(src, dst, where: str, problems: list):
    try:
        names = list(src)
    except READ_ERRORS as e:
        problems.append(f"{where} ({_short(e)})")
        return
    for k in names:
        try:
            obj = src[k]
            if isinstance(obj, h5py.Group):
                g = dst.create_group(k)
                _copy_attrs(obj, g, f"{where}{k}/", problems)
                _copy_tree(obj, g, f"{where}{k}/", problems)
            else:
                _like(dst, k, obj, obj[()])
        except READ_ERRORS as e:
            problems.append(f"{where}{k} ({_short(e)})")


def _copy_checkpoints(src, dst, problems: list):
    """Each slot of /checkpoint only where all of it reads: one that does not is left out (a slot
    marked incomplete by a run stopped while writing it is copied as it is, as repair keeps it)."""
    g = src["checkpoint"]
    out = dst.create_group("checkpoint")
    for k in list(g):
        try:
            obj = g[k]
            if isinstance(obj, h5py.Dataset):          # "current"
                _like(out, k, obj, obj[()])
                continue
        except READ_ERRORS as e:
            problems.append(f"/checkpoint/{k} ({_short(e)})")
            continue
        mine: list = []
        _copy_tree(obj, out.create_group(k), "", mine)
        if mine:
            del out[k]
            problems.append(f"checkpoint slot {k} ({mine[0]})")


def salvage(src_path: str, dst_path: str) -> dict:
    """Copy what reads of the run file at ``src_path`` (made whole in size by :func:`readable_copy`)
    into a new run file ``dst_path``; returns frames, frames_listed, time, series_rows, checkpoint,
    problems. DamagedRunFile (with the reason) when not even the file's root reads."""
    from .runfile import LIBVER, latest_checkpoint

    problems: list = []
    try:
        src = h5py.File(src_path, "r")
    except READ_ERRORS as e:
        raise DamagedRunFile(src_path, f"it does not open as HDF5 ({_short(e)})") from None
    with src, h5py.File(dst_path, "w", libver=LIBVER) as dst:
        _copy_attrs(src, dst, "/", problems)
        out = dict(frames=0, frames_listed=0, series_rows=0, time=None)
        for name in list(src) if _listable(src, problems) else []:
            try:
                obj = src[name]
            except READ_ERRORS as e:
                problems.append(f"/{name} ({_short(e)})")
                continue
            if name in ("frames", "series"):
                g = dst.create_group(name)
                keep, listed = _copy_rows(obj, g, name, problems)
                if name == "frames":
                    out.update(frames=keep, frames_listed=listed)
                    if keep:
                        out["time"] = [float(g["time"][0]), float(g["time"][keep - 1])]
                else:
                    out["series_rows"] = keep
            elif name == "checkpoint":
                _copy_checkpoints(src, dst, problems)
            elif isinstance(obj, h5py.Group):
                g = dst.create_group(name)
                _copy_attrs(obj, g, f"/{name}/", problems)
                _copy_tree(obj, g, f"/{name}/", problems)
            else:
                with contextlib.suppress(*READ_ERRORS):
                    _like(dst, name, obj, obj[()])
        out["checkpoint"] = latest_checkpoint(dst)[1]
    out["problems"] = problems
    return out


def _listable(src, problems) -> bool:
    try:
        list(src)
        return True
    except READ_ERRORS as e:
        problems.append(f"the root group ({_short(e)})")
        return False


def survey(path: str) -> dict:
    """:func:`salvage` into a private file, for a look: what of ``path`` survives (the file is not
    touched); also ``cut`` (the cut's description or None) and ``copy``, the salvaged file's path,
    which the caller deletes."""
    fd, a = tempfile.mkstemp(suffix=".h5")
    os.close(fd)
    fd, b = tempfile.mkstemp(suffix=".h5")
    os.close(fd)
    try:
        cut = readable_copy(path, a)
        from .superblock import clear_open_mark, is_marked_open

        if is_marked_open(a):
            clear_open_mark(a)
        out = salvage(a, b)
    except BaseException:
        os.unlink(b)
        raise
    finally:
        os.unlink(a)
    out.update(cut=cut, copy=b)
    return out
