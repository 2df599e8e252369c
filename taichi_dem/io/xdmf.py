"""XDMF sidecar of a run file (``RUN.xdmf`` beside ``RUN.h5``) for ParaView and VisIt.

The sidecar holds no numbers of its own: every array is a reference into the run file's datasets
(a hyperslab of frame k of ``/frames/*``, the static ``/particles/*``), and the derived ones (a rod's
shaft axis from its quaternion, the glyph size) are XDMF functions of them, evaluated by the reader.
Written in XDMF 2 syntax for ParaView's "XDMF Reader" (VTK's ``vtkXdmfReader``), which reads all of
it; ParaView 5.11's Xdmf3 readers read no hyperslab and so no particles. The quaternions are left
out (the XDMF 2 reader has no 4-component attribute: ParaView cuts a vector to 3); ``shaft_axis``
is what a glyph needs. A run of one particle has no function arrays (XDMF 2 reads a one-value array
in a function as a number).

Grids of the domain:

* ``particles``: a temporal collection, one grid per frame with the particles as points (all N ever
  created; ``alive`` says which are in the run) and point arrays ``species``, ``tag``, ``radius``,
  ``half_shaft``, ``mass``, ``velocity``, ``angular_velocity``, ``alive``,
  ``glyph_size`` ((2 half_shaft + 2 radius, 2 radius, 2 radius): a glyph's length along its axis and its
  diameter), and for runs with rods ``shaft_axis`` (the body z axis in the world) and ``shaft_length``.
* ``walls``: the walls' triangles at rest (``/walls``, :mod:`.walls`), cell array ``wall`` (index into
  the names in ``/walls`` attribute ``names``); ``coils``: the coils' centre lines as segments. A file
  written before ``/walls`` existed gets the renderer's outline instead (``outline``, inline numbers).

:class:`XdmfAppender` keeps the sidecar of a run being written in step with its frames: after each
frame is flushed to the HDF5 file the frame's grid and the closing tags are written over the old
closing tags in one write, so that a killed run's sidecar lists exactly the frames it can find (or
one fewer). :func:`write_xdmf` writes the whole sidecar of a file (``taichi-dem export --xdmf``,
``repair``, a resumed run, the end of a run).
"""
from __future__ import annotations

import errno
import os

import numpy as np

FRAME_VECTORS = ("velocity", "angular_velocity")


def sidecar_path(h5path: str) -> str:
    """``RUN.xdmf`` for ``RUN.h5`` (any other name: the name plus ``.xdmf``)."""
    root, ext = os.path.splitext(h5path)
    return (root if ext in (".h5", ".hdf5") else h5path) + ".xdmf"


def _type(dtype) -> str:
    dt = np.dtype(dtype)
    if dt == np.bool_ or dt.kind == "b":
        return 'NumberType="UChar" Precision="1"'
    kind = {"f": "Float", "i": "Int", "u": "UInt"}[dt.kind]
    return f'NumberType="{kind}" Precision="{dt.itemsize}"'


def _hdf(ref: str, dims, dtype) -> str:
    return f'<DataItem Dimensions="{" ".join(map(str, dims))}" {_type(dtype)} Format="HDF">{ref}</DataItem>'


def _slab(ref: str, k: int, n_frames: int, n: int, width, dtype, comp: int | None = None) -> str:
    """Frame k of a dataset (F, N[, width]); ``comp``: one column of it."""
    if width is None:
        sel, out, inner = f"{k} 0 1 1 1 {n}", f"{n}", (n_frames, n)
    elif comp is None:
        sel, out, inner = f"{k} 0 0 1 1 1 1 {n} {width}", f"{n} {width}", (n_frames, n, width)
    else:
        sel, out, inner = f"{k} 0 {comp} 1 1 1 1 {n} 1", f"{n}", (n_frames, n, width)
    rank = len(inner)
    return (f'<DataItem ItemType="HyperSlab" Dimensions="{out}" Type="HyperSlab">'
            f'<DataItem Dimensions="3 {rank}" Format="XML">{sel}</DataItem>{_hdf(ref, inner, dtype)}</DataItem>')


def _attr(name: str, kind: str, item: str, center: str = "Node") -> str:
    return f'<Attribute Name="{name}" AttributeType="{kind}" Center="{center}">{item}</Attribute>\n'


class _Layout:
    """What the frame grids need to know of a run file: names, sizes, types."""

    def __init__(self, h5name: str, n: int, float_dtype, particle_dtypes: dict, has_rods: bool):
        self.h5, self.n, self.float = h5name, n, np.dtype(float_dtype)
        self.pdt, self.has_rods = particle_dtypes, has_rods

    @classmethod
    def of(cls, f, h5name: str) -> "_Layout":
        p = f["particles"]
        return cls(h5name, int(p["mass"].shape[0]), f["frames/position"].dtype,
                   {k: p[k].dtype for k in ("species", "tag", "radius", "half_shaft", "mass")},
                   bool(np.any(p["half_shaft"][()] > 0)))

    def frame(self, k: int, n_frames: int, time: float) -> str:
        h, n, fl = self.h5, self.n, self.float

        def fr(name):
            return f"{h}:/frames/{name}"
        out = [f'<Grid Name="frame {k}" GridType="Uniform"><Time Value="{float(time)!r}"/>\n',
               f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1"/>\n',
               f'<Geometry GeometryType="XYZ">{_slab(fr("position"), k, n_frames, n, 3, fl)}</Geometry>\n']
        for name in ("species", "tag", "radius", "half_shaft", "mass"):
            out.append(_attr(name, "Scalar", _hdf(f"{h}:/particles/{name}", (n,), self.pdt[name])))
        for name in FRAME_VECTORS:
            out.append(_attr(name, "Vector", _slab(fr(name), k, n_frames, n, 3, fl)))
        out.append(_attr("alive", "Scalar", _slab(fr("alive"), k, n_frames, n, None, np.bool_)))
        if n == 1:                # XDMF 2 takes a one-value array in a function for a number: no functions
            return "".join(out) + "</Grid>\n"
        hs, rad = (_hdf(f"{h}:/particles/{name}", (n,), self.pdt[name]) for name in ("half_shaft", "radius"))
        # XDMF 2 functions: every operand of JOIN in parentheses, no scalar on the left of '-'
        out.append(_attr("glyph_size", "Vector", f'<DataItem ItemType="Function" Dimensions="{n} 3" '
                         f'Function="JOIN((2.0*($0+$1)), (2.0*$1), (2.0*$1))">{hs}{rad}</DataItem>'))
        if self.has_rods:
            q = "".join(_slab(fr("orientation"), k, n_frames, n, 4, fl, comp=c) for c in range(4))
            axis = ("JOIN((2.0*(($1*$3)+($0*$2))), (2.0*(($2*$3)-($0*$1))), "
                    "((($0*$0)+($3*$3))-(($1*$1)+($2*$2))))")
            out.append(_attr("shaft_axis", "Vector",
                             f'<DataItem ItemType="Function" Dimensions="{n} 3" Function="{axis}">{q}</DataItem>'))
            out.append(_attr("shaft_length", "Scalar",
                             f'<DataItem ItemType="Function" Dimensions="{n}" Function="(2.0*$0)">{hs}</DataItem>'))
        out.append("</Grid>\n")
        return "".join(out)


def _walls_grids(f, h5name: str, outline=None) -> str:
    """The walls' grids: from ``/walls`` where the file has it, else from ``outline`` (K, 2, 3) segments."""
    out = []
    w = f.get("walls")
    if w is not None and "points" in w:
        P = w["points"].shape[0]
        geo = f'<Geometry GeometryType="XYZ">{_hdf(f"{h5name}:/walls/points", (P, 3), w["points"].dtype)}</Geometry>\n'
        for grid, cells, kind, per in (("walls", "triangles", "Triangle", 3), ("coils", "lines", "Polyline", 2)):
            T = w[cells].shape[0]
            if T == 0:
                continue
            wall = "triangle_wall" if cells == "triangles" else "line_wall"
            out.append(f'<Grid Name="{grid}" GridType="Uniform">\n'
                       f'<Topology TopologyType="{kind}" NumberOfElements="{T}" NodesPerElement="{per}">'
                       f'{_hdf(f"{h5name}:/walls/{cells}", (T, per), w[cells].dtype)}</Topology>\n{geo}'
                       + _attr("wall", "Scalar", _hdf(f"{h5name}:/walls/{wall}", (T,), w[wall].dtype), "Cell")
                       + "</Grid>\n")
    elif outline is not None and len(outline):
        seg = np.asarray(outline, float).reshape(-1, 2, 3)
        K = len(seg)
        pts = " ".join(repr(float(v)) for v in seg.reshape(-1))
        con = " ".join(str(i) for i in range(2 * K))
        out.append(f'<Grid Name="outline" GridType="Uniform">\n'
                   f'<Topology TopologyType="Polyline" NumberOfElements="{K}" NodesPerElement="2">'
                   f'<DataItem Dimensions="{K} 2" NumberType="Int" Precision="4" Format="XML">{con}</DataItem>'
                   f'</Topology>\n<Geometry GeometryType="XYZ"><DataItem Dimensions="{2 * K} 3" NumberType="Float" '
                   f'Precision="8" Format="XML">{pts}</DataItem></Geometry>\n</Grid>\n')
    return "".join(out)


HEAD = '<?xml version="1.0" ?>\n<Xdmf Version="2.0">\n<Domain>\n'
COLLECTION = '<Grid Name="particles" GridType="Collection" CollectionType="Temporal">\n'
TAIL = "</Grid>\n</Domain>\n</Xdmf>\n"


def _document_head(f, h5name: str, outline=None) -> str:
    return HEAD + _walls_grids(f, h5name, outline) + COLLECTION


def write_xdmf(f, h5path: str, xdmf_path: str | None = None, outline=None) -> tuple[str, int]:
    """Write the whole sidecar of the open run file ``f`` (whose path is ``h5path``) to ``xdmf_path``
    (default :func:`sidecar_path`), atomically; returns (path, frames listed). ``outline``: wall
    segments (K, 2, 3) for a file without ``/walls``."""
    xdmf_path = xdmf_path or sidecar_path(h5path)
    name = _relative(h5path, xdmf_path)
    lay = _Layout.of(f, name)
    times = f["frames/time"][()]
    F = len(times)
    body = "".join(lay.frame(k, F, t) for k, t in enumerate(times))
    tmp = xdmf_path + ".tmp"
    with open(tmp, "w") as fh:
        fh.write(_document_head(f, name, outline) + body + TAIL)
    os.replace(tmp, xdmf_path)
    return xdmf_path, F


def _relative(h5path: str, xdmf_path: str) -> str:
    return os.path.relpath(os.path.abspath(h5path), os.path.dirname(os.path.abspath(xdmf_path)))


class XdmfAppender:
    """The sidecar of a run being written: :meth:`append` after each frame (see module doc)."""

    def __init__(self, f, h5path: str):
        self.path = sidecar_path(h5path)
        write_xdmf(f, h5path, self.path)
        self.layout = _Layout.of(f, _relative(h5path, self.path))
        self.fh = open(self.path, "r+b", buffering=0)   # one write() per append
        self.fh.seek(0, os.SEEK_END)
        self.pos = self.fh.tell() - len(TAIL.encode())

    def append(self, k: int, time: float):
        chunk = self.layout.frame(k, k + 1, time).encode()
        self.fh.seek(self.pos)
        data = chunk + TAIL.encode()
        if self.fh.write(data) != len(data):   # one write: the file always ends in whole closing tags
            self.fh.truncate(self.pos)         # a short write (disk full): back to the last whole frame
            self.fh.seek(self.pos)
            self.fh.write(TAIL.encode())
            raise OSError(errno.ENOSPC, f"{os.strerror(errno.ENOSPC)}: {self.path}")
        self.fh.flush()
        self.pos += len(chunk)

    def close(self):
        if self.fh is not None:
            self.fh.close()
            self.fh = None
