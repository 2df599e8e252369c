"""A run file as Python objects: :class:`Run` (what ``taichi_dem.open_run`` returns).

Everything decoded: JSON attributes as dicts, datasets as NumPy arrays. Small parts (attributes,
particles, series) are read when the file is opened; frames are read per quantity on first use
and kept, so that a large run costs only what one looks at. For the raw HDF5 file (h5py) use
:func:`taichi_dem.io.open_run`.
"""
from __future__ import annotations

import json
import os
from collections.abc import Mapping

import numpy as np

from .runfile import open_run as _open_h5
from .runfile import read_series


def _text(v):
    return v.decode() if isinstance(v, bytes) else v


def _json(v, default=None):
    v = _text(v)
    if v is None or v == "":
        return default
    try:
        return json.loads(v)
    except (TypeError, ValueError):
        return v


class _Frames(Mapping):
    """The frames of a run by quantity: ``time`` (F,) s, ``position`` (F, N, 3) m, ``orientation``
    (F, N, 4) w, x, y, z, ``velocity`` (F, N, 3) m/s, ``angular_velocity`` (F, N, 3) rad/s,
    ``alive`` (F, N) bool, ``container_offset`` (F, 3) m. Each is read on first use."""

    def __init__(self, path: str, names):
        self._path, self._names, self._cache = path, tuple(names), {}

    def __getitem__(self, name):
        if name not in self._names:
            raise KeyError(name)
        if name not in self._cache:
            with _open_h5(self._path) as f:
                a = f["frames"][name][()]
            self._cache[name] = a.astype(bool) if name == "alive" else a
        return self._cache[name]

    def __iter__(self):
        return iter(self._names)

    def __len__(self):
        return len(self._names)

    def __repr__(self):
        return f"<frames of {os.path.basename(self._path)}: {', '.join(self._names)}>"


class Run:
    """A taichi-dem run file, read.

    Attributes:

    - ``path``: the file; ``scene``, ``preset``: what ran;
    - ``config``: every scene parameter's value (dict); ``run_config``: the run's definition, as
      ``taichi-dem show RUN.h5 --config`` prints it (dict, or None for older files);
    - ``result``: the run's result, the ``run --json`` object (dict; None while the run is writing);
    - ``attrs``: every root attribute, JSON decoded (seed, arch, precision, dt, n_particles, ...);
    - ``particles``: per-particle constants (dict of (N,) arrays: species, radius, half_shaft, mass,
      tag, left_time, and left_position (N, 3));
    - ``frames``: the frames by quantity (a read-only mapping; see :class:`_Frames` for the keys);
    - ``series``: the time series (dict: ``time`` and one (T,) array per observable);
    - ``times``: the frames' times (s); ``len(run)``: the number of frames.

    :meth:`frame` gives one frame with the particle constants beside it; :meth:`to_xarray` the
    frames as an ``xarray.Dataset`` where xarray is installed.
    """

    def __init__(self, path: str):
        if not os.path.isfile(path):
            raise FileNotFoundError(f"no such run file: {path}")
        self.path = path
        with _open_h5(path) as f:
            fmt = str(_text(f.attrs.get("format", "")))
            if not fmt.startswith("taichi-dem/"):
                raise ValueError(f"{path} is not a taichi-dem run file (format {fmt!r})")
            self.attrs = {k: _json(v) if isinstance(_text(v), str) and _text(v)[:1] in "{[" else _text(v)
                          for k, v in f.attrs.items()}
            self.particles = {k: f["particles"][k][()] for k in f.get("particles", {})}
            self.series = read_series(f)
            names = list(f["frames"]) if "frames" in f else []
        self.scene = str(self.attrs.get("scene", ""))
        self.preset = str(self.attrs.get("preset", "")) or None
        self.config = self.attrs.get("config") or {}
        self.run_config = self.attrs.get("run_config") or None
        self.result = self.attrs.get("result") or None
        self.frames = _Frames(path, names)

    @property
    def times(self) -> np.ndarray:
        return self.frames["time"] if "time" in self.frames else np.zeros(0)

    def __len__(self) -> int:
        return len(self.times)

    def frame(self, k: int = -1) -> dict:
        """Frame k (negative: from the end) as a dict: ``frame``, ``time``, the frame quantities of
        that frame (``position``, ``orientation``, ``velocity``, ``angular_velocity``, ``alive``,
        ``container_offset``) and the particle constants (``radius``, ``half_shaft``, ``species``,
        ``tag``, ``mass``). IndexError outside the file."""
        n = len(self)
        i = k + n if k < 0 else k
        if not 0 <= i < n:
            raise IndexError(f"frame {k} is outside {self.path}, which has {n} frames")
        out = {"frame": i, "time": float(self.times[i])}
        for name in self.frames:
            if name != "time":
                out[name] = self.frames[name][i]
        for name in ("radius", "half_shaft", "species", "tag", "mass"):
            if name in self.particles:
                out[name] = self.particles[name]
        return out

    def to_xarray(self):
        """The frames as an ``xarray.Dataset`` (dims ``time``, ``particle``, ``xyz``/``wxyz``) with the
        particle constants as coordinates. ImportError without xarray."""
        import xarray as xr

        dims = {3: "xyz", 4: "wxyz"}
        data = {}
        for name, a in self.frames.items():
            if name == "time":
                continue
            if name == "container_offset":
                data[name] = (("time", "xyz"), a)
            else:
                data[name] = (("time", "particle") + ((dims[a.shape[2]],) if a.ndim == 3 else ()), a)
        coords = {"time": self.times}
        coords.update({k: ("particle", v) for k, v in self.particles.items() if v.ndim == 1})
        return xr.Dataset(data, coords=coords, attrs={"scene": self.scene, "preset": self.preset or ""})

    def __repr__(self):
        return (f"<taichi_dem Run {self.path!r}: scene {self.scene}, preset {self.preset}, {len(self)} frames, "
                f"{len(self.particles.get('radius', ()))} particles>")


def read(path: str) -> Run:
    """:class:`Run` of the file at ``path``."""
    return Run(path)
