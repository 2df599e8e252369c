"""What can go wrong with the medium a run file lives on, told in one line (docs/faults.md).

- **No room**: a write that fails for lack of space (``ENOSPC``, ``EDQUOT``, or ``EFBIG`` past a
  file-size limit) is raised by :class:`~taichi_dem.io.runfile.RunWriter` as :class:`NoRoom`, which
  carries what the file durably holds (frames, the newest whole checkpoint). h5py reports such a
  failure as a ``RuntimeError`` whose text holds ``errno = 28``: :func:`no_room_errno` reads both.
- **Damage**: a file cut short (an interrupted copy) is told from its superblock, whose end-of-file
  address then lies past the file's end (:func:`cut_damage`), before HDF5 reads anything (an HDF5
  SWMR reader retries a read past the end for minutes); other damage shows as an error when a part
  is read. Both are raised as :class:`DamagedRunFile`, naming the file and what is damaged.
- **A writer elsewhere**: :func:`writers_of` lists the other processes that hold a file open for
  writing (Linux ``/proc``), so that ``repair`` and ``run --resume`` never touch a file a run writes.
- **A folder not writable**: :func:`check_writable_dir` tries a file there before a run starts.
"""
from __future__ import annotations

import errno
import os
import re
import tempfile

NO_ROOM = {errno.ENOSPC: "disk full", errno.EDQUOT: "disk quota exceeded", errno.EFBIG: "file size limit reached"}
ADVICE = {errno.ENOSPC: "free space", errno.EDQUOT: "free space", errno.EFBIG: "raise the file-size limit (ulimit -f)"}


def no_room_errno(exc: BaseException | None) -> int | None:
    """The errno of ``exc`` (or of an exception it was raised from) when it says the medium has no room."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if getattr(exc, "errno", None) in NO_ROOM:
            return exc.errno
        m = re.search(r"errno = (\d+)", str(exc))        # HDF5's text: "file write failed: ..., errno = 28"
        if m and int(m.group(1)) in NO_ROOM:
            return int(m.group(1))
        exc = exc.__cause__ or exc.__context__
    return None


class NoRoom(OSError):
    """A run file's write failed for lack of room. ``frames``: frames the file durably holds, ``time``:
    the last one's time (s, or None), ``checkpoint``: the newest whole checkpoint's time (s, or None)."""

    def __init__(self, err: int, path: str, frames: int, time, checkpoint):
        super().__init__(err, f"{NO_ROOM.get(err, os.strerror(err))} writing {path}")
        self.path, self.frames, self.time, self.checkpoint = path, frames, time, checkpoint
        self.reason = NO_ROOM.get(err, os.strerror(err))
        self.advice = ADVICE.get(err, "free space")
        quiet_no_room_reports()


def quiet_no_room_reports():
    """h5py's reports of handles that could not write their data for lack of room, as they are freed,
    are not printed (the one line of :class:`NoRoom` tells the fault). Cython prints such a report in
    two parts: the traceback through ``sys.excepthook``, then "Exception ignored in ... __dealloc__"
    through ``sys.unraisablehook``; both hooks get a filter that drops these and passes on the rest.
    Installed when a run file is opened for writing (a write can fail in a deallocation before any
    :class:`NoRoom` is raised) and again by NoRoom; idempotent."""
    import sys

    def from_dealloc(tb) -> bool:
        while tb is not None and tb.tb_next is not None:
            tb = tb.tb_next
        return tb is not None and "_objects.pyx" in tb.tb_frame.f_code.co_filename

    shown = sys.unraisablehook
    if not getattr(shown, "no_room_quiet", False):
        def hook(u):
            if no_room_errno(u.exc_value) is not None and "dealloc" in repr(getattr(u, "object", "")).lower():
                return
            shown(u)
        hook.no_room_quiet = True
        sys.unraisablehook = hook
    told = sys.excepthook
    if not getattr(told, "no_room_quiet", False):
        def excepthook(kind, value, tb):
            if no_room_errno(value) is not None and from_dealloc(tb):
                return
            told(kind, value, tb)
        excepthook.no_room_quiet = True
        sys.excepthook = excepthook


class DamagedRunFile(OSError):
    """A run file that cannot be read whole: ``what`` says what is damaged."""

    def __init__(self, path: str, what: str):
        super().__init__(f"{path} is damaged: {what}")
        self.path, self.what = path, what


class BusyRunFile(OSError):
    """A run file another process holds open for writing."""


class OutputNotWritable(PermissionError):
    """The folder a run would write into does not take a new file."""


def superblock_eof(path: str) -> int | None:
    """The end-of-file address a version 2/3 superblock stores (what the file's size must be), or None."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(12 + 4 * 8)
    except OSError:
        return None
    if head[:8] != b"\x89HDF\r\n\x1a\n" or len(head) < 12 or head[8] not in (2, 3):
        return None
    size = head[9]                       # size of offsets: base, extension, end of file, root group
    if size not in (2, 4, 8) or len(head) < 12 + 4 * size:
        return None
    base = int.from_bytes(head[12:12 + size], "little")
    eof = int.from_bytes(head[12 + 2 * size:12 + 3 * size], "little")
    return base + eof


def cut_damage(path: str) -> str | None:
    """What is damaged when the file is shorter than its superblock says (a cut copy), else None."""
    eof = superblock_eof(path)
    try:
        size = os.path.getsize(path)
    except OSError:
        return None
    if eof is not None and size < eof:
        return (f"cut short: {size} of its {eof} bytes are there ({100.0 * size / eof:.0f} %; an interrupted "
                f"copy or transfer?)")
    return None


def writers_of(path: str) -> list[tuple[int, str]]:
    """(pid, command line) of every other process holding ``path`` open for writing (Linux /proc;
    elsewhere an empty list)."""
    try:
        st = os.stat(path)
    except OSError:
        return []
    me, out = os.getpid(), []
    try:
        pids = [int(p) for p in os.listdir("/proc") if p.isdigit()]
    except OSError:
        return []
    for pid in pids:
        if pid == me:
            continue
        fd_dir = f"/proc/{pid}/fd"
        try:
            fds = os.listdir(fd_dir)
        except OSError:
            continue
        for fd in fds:
            try:
                s = os.stat(os.path.join(fd_dir, fd))
                if (s.st_dev, s.st_ino) != (st.st_dev, st.st_ino):
                    continue
                with open(f"/proc/{pid}/fdinfo/{fd}") as fh:
                    flags = int(next(ln for ln in fh if ln.startswith("flags:")).split()[1], 8)
            except (OSError, StopIteration, ValueError):
                continue
            if flags & os.O_ACCMODE in (os.O_WRONLY, os.O_RDWR):
                try:
                    with open(f"/proc/{pid}/cmdline", "rb") as fh:
                        cmd = fh.read().replace(b"\0", b" ").decode(errors="replace").strip()
                except OSError:
                    cmd = "?"
                out.append((pid, cmd))
                break
    return out


def check_not_busy(path: str, what: str) -> None:
    """BusyRunFile in one line when another process writes ``path``."""
    w = writers_of(path)
    if w:
        pid, cmd = w[0]
        cmd = cmd if len(cmd) <= 80 else cmd[:77] + "..."
        raise BusyRunFile(f"{what} {path}: process {pid} ({cmd}) still has it open for writing; wait for it to "
                          f"end, or stop it with kill -TERM {pid} (it then writes a final checkpoint)")


def check_writable_dir(path: str) -> None:
    """OutputNotWritable in one line unless a new file can be made in the folder of ``path`` (or, where
    that folder does not exist yet, in its nearest existing parent). Tried, not inferred from the mode
    bits: root passes those, a read-only mount does not."""
    d = os.path.dirname(os.path.abspath(path))
    probe = d
    while not os.path.isdir(probe):
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    try:
        fd, tmp = tempfile.mkstemp(prefix=".taichi-dem-probe-", dir=probe)
    except OSError as e:
        raise OutputNotWritable(f"{path}: cannot write into {probe} ({e.strerror or e}); choose another --out") \
            from None
    os.close(fd)
    os.unlink(tmp)
