"""VTK XML files of a run's frames (``taichi-dem export RUN.h5 --vtk DIR``): one ``.vtu`` per frame and
a ``.pvd`` collection that lists them with their times.

For the tools that read VTK's own files and not XDMF (pyvista, meshio, Blender's importers, a
LIGGGHTS user's ``dump custom/vtk`` habits). Unlike the XDMF sidecar these files copy the numbers
(about the run file's size again, uncompressed). Each frame is an UnstructuredGrid of the particles
alive in it, one VTK_VERTEX cell per particle, with the point arrays of the sidecar: ``id`` (the
particle's index in the run file), ``species``, ``tag``, ``radius``, ``half_shaft``, ``mass``,
``velocity``, ``angular_velocity``, ``glyph_size`` and, for runs with rods, ``shaft_axis`` and
``shaft_length``. Arrays are inline base64 ("binary" in VTK's terms, UInt32 headers, little endian).
"""
from __future__ import annotations

import base64
import os
from xml.sax.saxutils import quoteattr

import numpy as np

from ..engine.model import quat_axis_np

_VTK_TYPES = {"f4": "Float32", "f8": "Float64", "i1": "Int8", "i4": "Int32", "i8": "Int64", "u1": "UInt8"}
VTK_VERTEX = 1


def _array(name: str, a: np.ndarray) -> str:
    a = np.ascontiguousarray(a)
    if a.dtype == np.bool_:
        a = a.astype(np.uint8)
    a = a.astype(a.dtype.newbyteorder("<"), copy=False)
    kind = _VTK_TYPES[f"{a.dtype.kind}{a.dtype.itemsize}"]
    comps = 1 if a.ndim == 1 else a.shape[1]
    raw = a.tobytes()
    payload = base64.b64encode(np.uint32(len(raw)).tobytes() + raw).decode("ascii")
    return (f'<DataArray type="{kind}" Name={quoteattr(name)} NumberOfComponents="{comps}" '
            f'format="binary">{payload}</DataArray>')


def particle_arrays(frame: dict, particles: dict) -> dict:
    """{name: (n,) or (n, 3) array} of one frame's live particles: ``frame`` holds ``position``,
    ``orientation``, ``velocity``, ``angular_velocity``, ``alive`` of that frame, ``particles`` the
    constants (``radius``, ``half_shaft``, ``species``, ``tag``, ``mass``)."""
    live = np.asarray(frame["alive"], bool)
    r = particles["radius"][live]
    h = particles["half_shaft"][live]
    out = {"id": np.nonzero(live)[0].astype(np.int32)}
    for name in ("species", "tag"):
        out[name] = particles[name][live].astype(np.int32)
    for name in ("radius", "half_shaft", "mass"):
        out[name] = particles[name][live]
    for name in ("velocity", "angular_velocity"):
        out[name] = frame[name][live]
    out["glyph_size"] = np.stack([2 * h + 2 * r, 2 * r, 2 * r], axis=1)
    if np.any(particles["half_shaft"] > 0):
        out["shaft_axis"] = quat_axis_np(np.asarray(frame["orientation"][live], float)).astype(r.dtype)
        out["shaft_length"] = 2 * h
    return out


def write_vtu(path: str, points: np.ndarray, arrays: dict) -> None:
    """An UnstructuredGrid file of ``points`` (n, 3) as vertex cells with point ``arrays``."""
    n = len(points)
    body = [f'<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" '
            f'header_type="UInt32">\n<UnstructuredGrid>\n<Piece NumberOfPoints="{n}" NumberOfCells="{n}">',
            "<PointData>", *(_array(k, v) for k, v in arrays.items()), "</PointData>",
            "<Points>", _array("Points", np.asarray(points).reshape(n, 3)), "</Points>",
            "<Cells>", _array("connectivity", np.arange(n, dtype=np.int64)),
            _array("offsets", np.arange(1, n + 1, dtype=np.int64)),
            _array("types", np.full(n, VTK_VERTEX, np.uint8)), "</Cells>",
            "</Piece>\n</UnstructuredGrid>\n</VTKFile>\n"]
    tmp = path + ".part"
    with open(tmp, "w") as fh:
        fh.write("\n".join(body))
    os.replace(tmp, path)


def write_pvd(path: str, entries) -> None:
    """The collection file listing ``entries`` (time s, file path relative to the .pvd's folder)."""
    rows = "\n".join(f'<DataSet timestep="{t!r}" part="0" file={quoteattr(p)}/>' for t, p in entries)
    tmp = path + ".part"
    with open(tmp, "w") as fh:
        fh.write('<?xml version="1.0"?>\n<VTKFile type="Collection" version="1.0" byte_order="LittleEndian">\n'
                 f"<Collection>\n{rows}\n</Collection>\n</VTKFile>\n")
    os.replace(tmp, path)


def export_vtk(f, out_dir: str, stem: str, every: int = 1) -> tuple[str, int]:
    """Every ``every``-th frame of the open run file ``f`` as ``out_dir/stem_KKKKK.vtu`` and
    ``out_dir/stem.pvd``; returns (pvd path, frames written)."""
    os.makedirs(out_dir, exist_ok=True)
    fr = f["frames"]
    n_frames = int(fr["time"].shape[0])
    particles = {k: f["particles"][k][()] for k in ("radius", "half_shaft", "species", "tag", "mass")}
    entries = []
    for k in range(0, n_frames, every):
        frame = {name: fr[name][k] for name in ("position", "orientation", "velocity", "angular_velocity", "alive")}
        arrays = particle_arrays(frame, particles)
        name = f"{stem}_{k:05d}.vtu"
        write_vtu(os.path.join(out_dir, name), frame["position"][np.asarray(frame["alive"], bool)], arrays)
        entries.append((float(fr["time"][k]), name))
    pvd = os.path.join(out_dir, f"{stem}.pvd")
    write_pvd(pvd, entries)
    return pvd, len(entries)
