"""HDF5 run file, format ``taichi-dem/1`` (SPEC §5).

Layout::

    /                 attrs: format, scene, preset, config (JSON of every parameter), version, seed,
                             arch, precision, dt, n_particles, container, run_config (JSON: the run's
                             definition, taichi_dem.app.runconfig), result
    /particles/       species, radius, half_shaft, mass, tag            (N,)   N = all particles ever created
                      left_time (N,), left_position (N,3): when and where a particle left (NaN while alive)
    /frames/          time (F,), position (F,N,3), orientation (F,N,4; w,x,y,z), velocity (F,N,3),
                      angular_velocity (F,N,3), alive (F,N), container_offset (F,3)
    /series/          time (T,), <observable> (T,)
    /walls/           points (P,3), triangles (T,3), triangle_wall (T,), lines (L,2), line_wall (L,); attr names:
                      the walls at rest as a mesh (taichi_dem.io.walls), for other tools; optional
    /checkpoint/      0/, 1/: two complete states for resume (taichi_dem.io.checkpoint), written in turn;
                      current: JSON {slot, step_count, time} of the newer one

Crash safety: the file is set up as ``RUN.h5.part`` (every dataset created, both checkpoint slots
written), closed, renamed to ``RUN.h5`` and reopened in HDF5 SWMR-write mode, in which the library
orders its metadata writes so that the file on disk is consistent after every flush; it is flushed
after every frame. A frame or series row counts once its time is written, and the times go in by a
second flush after the one that holds the values (:meth:`RunWriter._commit`). A ``kill -9`` at any
moment leaves a file holding every frame flushed before it (or, before the first frame, no ``RUN.h5``
at all). Such a file is still marked "open for writing"
in its superblock: :func:`open_run` opens it anyway (SWMR read, else a copy with the mark cleared)
and :func:`.repair.repair` clears the mark in place (``run --resume`` does). A checkpoint slot is marked
incomplete before it is rewritten, so one of the two is always whole.

No room (:mod:`.faults`, :mod:`.room`): a write that fails for lack of space raises :class:`~.faults.NoRoom`
holding what the file durably has. While frames are written a reserve file ``RUN.h5.reserve``
(:data:`RESERVE` bytes plus two frames) stands beside the run file; :meth:`RunWriter.recover` deletes
it and writes again what the failed flush held, so that the final checkpoint and the result fit and
the file closes cleanly. Where even that fails, :meth:`RunWriter.abandon` leaves the file as a
``kill -9`` would (every frame flushed before the fault readable) and :func:`abandoned` tells the
caller to end the process with ``os._exit``: HDF5 would crash at exit flushing what cannot be written.

Beside the file, ``RUN.xdmf`` (:mod:`.xdmf`) lets ParaView and VisIt read it: written with the first
frame, extended after each frame's flush, rewritten whole at close.
"""
from __future__ import annotations

import json
import os

import h5py
import numpy as np

from .. import __version__
from .checkpoint import checkpoint_info, json_default, put_json, save_checkpoint
from .faults import NoRoom, quiet_no_room_reports
from .room import RoomKeeper
from .reading import OpenForWriteWarning, latest_checkpoint, open_run, read_run, read_series  # noqa: F401
from .xdmf import XdmfAppender, write_xdmf

FORMAT = "taichi-dem/1"   # the run-file contract of SPEC §5; bump on an incompatible change
# HDF5 1.10 file format (the least SWMR needs), not the library's latest: h5py's HDF5 2.0 writes by
# default objects that HDF5 1.x (ParaView, VisIt, VTK, Debian's h5dump) cannot read
LIBVER = ("v110", "v110")
FRAME_FIELDS = {"position": 3, "orientation": 4, "velocity": 3, "angular_velocity": 3}
RESERVE = 256 * 1024      # bytes kept free beside a run file being written, plus two frames (see module doc)


def frame_bytes(n: int, precision: str = "f32") -> int:
    """Bytes of one frame of n particles, uncompressed (13 floats and a flag a particle)."""
    return n * (13 * (8 if precision == "f64" else 4) + 1) + 32


class OutputExistsError(FileExistsError):
    pass


class RunWriter(RoomKeeper):
    def __init__(self, path: str, *, scene: str, preset: str | None, config: dict, particles, meta: dict | None = None,
                 overwrite: bool = False, precision: str = "f32", walls: dict | None = None, xdmf: bool = True):
        if os.path.exists(path) and not overwrite:
            raise OutputExistsError(f"{path} exists; pass --overwrite to replace it")
        d = os.path.dirname(os.path.abspath(path))
        os.makedirs(d, exist_ok=True)
        self.path = path
        self.xdmf, self.want_xdmf = None, xdmf
        quiet_no_room_reports()    # h5py's reports of a write that failed as a handle is freed
        self._reset_room(reserve=RESERVE + 2 * frame_bytes(particles.n, precision))
        self.f = None
        try:
            with self._room():
                self.f = h5py.File(path + ".part", "w", libver=LIBVER)   # renamed by begin_swmr (or close)
                self._setup(scene, preset, config, particles, meta, precision, walls)
        except NoRoom:
            self.discard()
            raise

    def _setup(self, scene, preset, config, particles, meta, precision, walls):
        self.n = particles.n
        self.float = np.float64 if precision == "f64" else np.float32
        a = self.f.attrs
        a["format"] = FORMAT
        a["scene"] = scene
        a["preset"] = preset or ""
        a["config"] = json.dumps(config, sort_keys=True, default=json_default)
        a["version"] = __version__
        for k, v in (meta or {}).items():
            a[k] = json.dumps(v, default=json_default) if isinstance(v, (dict, list)) else v
        g = self.f.create_group("particles")
        g["species"] = particles.species.astype(np.int32)
        g["radius"] = particles.radius
        g["half_shaft"] = particles.half_shaft
        g["mass"] = particles.mass
        g["tag"] = particles.tag.astype(np.int32)
        g.create_dataset("left_time", data=np.full(self.n, np.nan), chunks=True)
        g.create_dataset("left_position", data=np.full((self.n, 3), np.nan), chunks=True)
        if walls is not None:
            write_walls(self.f, walls)
        fr = self.f.create_group("frames")
        n = self.n
        fr.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(256,))
        for name, k in FRAME_FIELDS.items():
            fr.create_dataset(name, shape=(0, n, k), maxshape=(None, n, k), dtype=self.float,
                              chunks=(1, n, k), compression="gzip", compression_opts=1, shuffle=True)
        fr.create_dataset("alive", shape=(0, n), maxshape=(None, n), dtype=np.bool_, chunks=(1, n))
        fr.create_dataset("container_offset", shape=(0, 3), maxshape=(None, 3), dtype=np.float64, chunks=(256, 3))
        self.f.create_group("series").create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64,
                                                     chunks=(1024,))
        self.f.flush()

    @classmethod
    def reopen(cls, path: str, after_time: float, next_frame: float | None = None,
               next_series: float | None = None) -> "RunWriter":
        """Open an existing run file to continue it: frames and series later than ``after_time`` (s),
        and those at or after the resumed run's ``next_frame`` / ``next_series`` (s: the times it writes
        next, e.g. the frame at t = 0 of a checkpoint taken before it), are dropped (the resumed run writes
        them again). A file left by a crash is repaired first."""
        self = cls.__new__(cls)
        self.path = path
        self.xdmf, self.want_xdmf = None, True
        quiet_no_room_reports()
        try:
            self.f = h5py.File(path, "a", libver=LIBVER)
        except OSError:
            from .repair import repair

            repair(path)
            self.f = h5py.File(path, "a", libver=LIBVER)
        self.n = int(self.f["particles/mass"].shape[0])
        self.float = self.f["frames/position"].dtype.type
        self._reset_room(reserve=RESERVE + 2 * frame_bytes(self.n, "f64" if self.float == np.float64 else "f32"))
        self.durable_checkpoint = (latest_checkpoint(self.f)[1] or {}).get("time")
        eps = 1e-9 * max(1.0, abs(after_time))
        for gname, t_next in (("frames", next_frame), ("series", next_series)):
            g = self.f[gname]
            t = g["time"][()]
            keep = int(np.searchsorted(t, after_time + eps, side="right"))
            if t_next is not None:
                keep = min(keep, int(np.searchsorted(t, t_next - eps, side="left")))
            for ds in g.values():
                if ds.shape[0] > keep:
                    ds.resize(keep, axis=0)
        if "result" in self.f.attrs:   # the earlier segment's end: no longer the file's (the run writes its own)
            del self.f.attrs["result"]
        self.f.flush()
        t = self.f["frames/time"]
        self.durable_frames = int(t.shape[0])
        self.durable_time = float(t[-1]) if t.shape[0] else None
        return self

    def add_series(self, names):
        """Create the series datasets ``names`` (needed before :meth:`begin_swmr`)."""
        s = self.f["series"]
        k = s["time"].shape[0] + len(self._series_pending)
        for name in names:
            if name not in s:
                s.create_dataset(name, shape=(k,), maxshape=(None,), dtype=np.float64, chunks=(1024,),
                                 fillvalue=np.nan)

    def write_checkpoint(self, sim, **kw):
        """Write the state of ``sim`` into the older of the two slots /checkpoint/{0,1} (kw: as
        :func:`taichi_dem.io.checkpoint.save_checkpoint`)."""
        with self._room():
            g = self.f.require_group("checkpoint")
            infos = [checkpoint_info(g[str(k)]) if str(k) in g else None for k in (0, 1)]
            slot = min((0, 1), key=lambda k: -1 if infos[k] is None else infos[k]["step_count"])
            sg = g.require_group(str(slot))
            if "complete" in sg:
                put_json(sg, "complete", {"step_count": -1, "time": float("nan")})
                self.f.flush()
            save_checkpoint(sim, sg, **kw)
            self._commit()
            put_json(g, "current", {"slot": slot, "step_count": int(sim.step_count), "time": float(sim.time)})
            self.f.flush()
        self.durable_checkpoint = float(sim.time)

    def begin_swmr(self):
        """From now on no object is created; every flush leaves a consistent file (see module doc)."""
        with self._room():
            self._close_and_place()
            fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
            fapl.set_libver_bounds(h5py.h5f.LIBVER_V110, h5py.h5f.LIBVER_V110)
            self.f = h5py.File(h5py.h5f.open(os.fsencode(self.path), h5py.h5f.ACC_RDWR | h5py.h5f.ACC_SWMR_WRITE,
                                             fapl=fapl))
            self._hold_datasets()
            self._make_reserve()

    def _hold_datasets(self):
        """Keep one handle of every dataset open while writing: HDF5 writes a dataset's cached chunks
        when its last handle closes, and a handle closed while the disk is full leaves h5py's state
        broken (a crash at the file's close); with one held, closing the others writes nothing."""
        self._held = []
        self.f.visititems(lambda name, obj: self._held.append(obj) if isinstance(obj, h5py.Dataset) else None)

    def _close_and_place(self):
        self._held = []
        name = self.f.filename
        self._commit()
        self.f.close()
        self.f = None
        if name != self.path and name.endswith(".part"):
            os.replace(name, self.path)

    def mark_left(self, i: int, time: float, position):
        if self.f is None:          # abandoned: the particle's leaving is in the checkpoint's schedule
            return
        with self._room():
            p = self.f["particles"]
            p["left_time"][i] = time
            p["left_position"][i] = position

    @property
    def n_frames(self) -> int:
        return int(self.f["frames/time"].shape[0])

    def write_frame(self, state: dict):
        """Append one frame from ``Simulation.read()``; flushed before returning."""
        with self._room():
            fr = self.f["frames"]
            k = self.n_frames
            for name in list(FRAME_FIELDS) + ["alive"]:
                ds = fr[name]
                ds.resize(k + 1, axis=0)
                ds[k] = state[name]
            fr["container_offset"].resize(k + 1, axis=0)
            fr["container_offset"][k] = state["container_offset"]
            self._commit(frame_time=float(state["time"]))
            self.durable_frames, self.durable_time = k + 1, float(state["time"])
            if self.want_xdmf:       # after the flush: the sidecar never lists a frame the file lacks
                if self.xdmf is None:
                    self.xdmf = XdmfAppender(self.f, self.path)
                else:
                    self.xdmf.append(k, float(state["time"]))

    def write_series(self, time: float, values: dict):
        with self._room():
            self._write_series(time, values)

    def _write_series(self, time: float, values: dict):
        s = self.f["series"]
        k = s["time"].shape[0] + len(self._series_pending)
        if not self.f.swmr_mode:
            self.add_series(values)
        for name, v in values.items():
            if name not in s:
                continue   # a series that appeared after the set-up (SWMR: no new datasets)
            ds = s[name]
            ds.resize(k + 1, axis=0)
            ds[k] = float(v)
        for name in s:
            if name != "time" and name not in values:
                s[name].resize(k + 1, axis=0)
        self._series_pending.append(float(time))     # its time goes in at the next commit (module doc)

    def _commit(self, frame_time: float | None = None):
        """Flush what was written, then extend the ``time`` datasets (series rows written since the last
        commit, and the frame at ``frame_time``) and flush again. Within one flush HDF5 may write the
        datasets' new sizes in any order: a kill in the middle of one could leave a time row whose values
        are not there. So a row's time reaches the file only after all its values are on disk; a row counts
        once its time is there, and values beyond the time's length are dropped on reading and resume."""
        self.f.flush()
        if self._series_pending:
            t = self.f["series/time"]
            k = t.shape[0]
            t.resize(k + len(self._series_pending), axis=0)
            t[k:] = self._series_pending
            self._series_pending = []
        if frame_time is not None:
            t = self.f["frames/time"]
            k = t.shape[0]
            t.resize(k + 1, axis=0)
            t[k] = frame_time
        self.f.flush()

    def set_attrs(self, **kw):
        if self.f is None:
            return
        with self._room():
            if self.f.swmr_mode:   # attributes cannot change in SWMR mode: reopen normally
                self._commit()     # a failure here raises; one in close() would crash HDF5
                self._held = []
                self.f.close()
                self.f = h5py.File(self.path, "a", libver=LIBVER)
            for k, v in kw.items():
                self.f.attrs[k] = json.dumps(v, default=json_default) if isinstance(v, (dict, list)) else v
            self.f.flush()

    def close(self):
        """Close the file (and the reserve). After a NoRoom the sidecar is kept as appended where
        rewriting it whole does not fit; a file that cannot be closed for lack of room is abandoned."""
        if self.xdmf is not None:
            with self._room_ok():
                self.xdmf.close()
            self.xdmf = None
        self._drop_reserve()
        if self.f is None:
            return
        if self.fault is not None:
            self.abandon()
            return
        if self.want_xdmf:
            with self._room_ok():
                write_xdmf(self.f, self.path)     # the whole sidecar, every frame with the final sizes
        try:
            with self._room():
                self._close_and_place()
        except NoRoom:
            self.abandon()
            raise


def write_walls(f, walls: dict):
    """The walls' mesh (:func:`taichi_dem.io.walls.wall_geometry`) as ``/walls`` of an open run file."""
    g = f.create_group("walls")
    for k in ("points", "triangles", "triangle_wall", "lines", "line_wall"):
        g[k] = walls[k]
    g.attrs["names"] = json.dumps(list(walls["names"]))
