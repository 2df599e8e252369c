"""The no-room side of :class:`.runfile.RunWriter` (see the run file's module doc): every write goes
through :meth:`RoomKeeper._room`, which turns a failure for lack of space into :class:`~.faults.NoRoom`
holding what the file durably has; the reserve file ``RUN.h5.reserve`` beside the run file is what
:meth:`RoomKeeper.recover` frees to finish cleanly; :meth:`RoomKeeper.abandon` leaves the file as a
``kill -9`` would, and :func:`abandoned` tells the caller to end the process with ``os._exit``."""
from __future__ import annotations

import contextlib
import os

from .faults import NoRoom, no_room_errno
from .xdmf import sidecar_path

_ABANDONED = []           # h5py files left unclosed after a write failed for lack of room


def abandoned() -> bool:
    """Whether a run file was left unclosed after a failed write (end the process with ``os._exit``)."""
    return bool(_ABANDONED)


class RoomKeeper:
    """Mixed into the run-file writer, which holds ``path``, ``f`` (the h5py file), ``xdmf`` and
    ``_commit`` (the flush that :meth:`recover` retries)."""

    def _reset_room(self, reserve: int):
        self.reserve_bytes, self.reserve_path = int(reserve), None
        self.fault = None                  # the NoRoom of a failed write, until recover() succeeds
        self.durable_frames, self.durable_time, self.durable_checkpoint = 0, None, None
        self._series_pending = []          # times of series rows whose values are written (see _commit)

    @contextlib.contextmanager
    def _room(self):
        """A write: one that fails for lack of room raises NoRoom (and no later write is tried)."""
        if self.fault is not None:
            raise self.fault
        try:
            yield
        except Exception as e:
            err = no_room_errno(e)
            if err is None:
                raise
            self.fault = NoRoom(err, self.path, self.durable_frames, self.durable_time, self.durable_checkpoint)
            raise self.fault from None

    def _make_reserve(self):
        path = self.path + ".reserve"
        try:
            with open(path, "wb") as fh:
                if hasattr(os, "posix_fallocate"):
                    os.posix_fallocate(fh.fileno(), 0, self.reserve_bytes)
                else:                                   # pragma: no cover (not Linux)
                    fh.write(b"\0" * self.reserve_bytes)
        except OSError:
            with contextlib.suppress(OSError):
                os.unlink(path)
            raise
        self.reserve_path = path

    def _drop_reserve(self):
        if self.reserve_path is not None:
            with contextlib.suppress(OSError):
                os.unlink(self.reserve_path)
            self.reserve_path = None

    def recover(self) -> bool:
        """After a NoRoom: delete the reserve and write what the failed flush held. True when the
        file is whole again (later writes are tried again), False when there is still no room."""
        self._drop_reserve()
        if self.f is None:
            return False
        try:
            self._commit()
        except Exception:
            return False
        self.fault = None
        t = self.f["frames/time"]
        self.durable_frames = int(t.shape[0])
        self.durable_time = float(t[-1]) if t.shape[0] else None
        return True

    def abandon(self):
        """Stop writing without closing (see module doc): the file stays as the last good flush left it."""
        self._drop_reserve()
        if self.xdmf is not None:
            with contextlib.suppress(OSError):
                self.xdmf.close()
            self.xdmf = None
        if self.f is not None:
            _ABANDONED.append((self.f, getattr(self, "_held", [])))
            self.f, self._held = None, []
        if self.fault is None:
            self.fault = NoRoom(28, self.path, self.durable_frames, self.durable_time, self.durable_checkpoint)

    def discard(self):
        """Abandon a file not yet placed (``RUN.h5.part``, before the first frame) and delete it."""
        placed = self.f is None or self.f.filename == self.path
        self.abandon()
        if not placed:
            with contextlib.suppress(OSError):
                os.unlink(self.path + ".part")

    @contextlib.contextmanager
    def _room_ok(self):
        """A write to the sidecar that may fail for lack of room without harm (its appended form stays)."""
        try:
            yield
        except OSError as e:
            if no_room_errno(e) is None:
                raise
            with contextlib.suppress(OSError):
                os.unlink(sidecar_path(self.path) + ".tmp")
