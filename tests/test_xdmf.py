"""The XDMF sidecar (issue 19): read back with VTK's XDMF reader (the one ParaView's "XDMF Reader" is
built on), every frame and array equals the run file's; the walls' mesh has the right geometry."""
import json
import math

import h5py
import numpy as np
import pytest

from taichi_dem.app.cli import main
from taichi_dem.engine.model import Coil, Cylinder, Model, Particles, Plane
from taichi_dem.engine.moving_walls import Mesh
from taichi_dem.io import RunWriter
from taichi_dem.io.walls import plane_polygon, wall_geometry
from taichi_dem.io.xdmf import sidecar_path

from helpers import model as make_model

vtk_xdmf = pytest.importorskip("vtkmodules.vtkIOXdmf2", reason="VTK (pip install vtk) has the XDMF reader")


def read_xdmf(path):
    """[(time, {grid name: {"points", "cells" (K, n), array name: values}})] for every time step, by VTK."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as S

    r = vtk_xdmf.vtkXdmfReader()
    r.SetFileName(str(path))
    r.UpdateInformation()
    out = []
    for t in r.GetOutputInformation(0).Get(S.TIME_STEPS()) or ():
        r.UpdateTimeStep(t)
        mb = r.GetOutputDataObject(0)
        grids = {}
        for b in range(mb.GetNumberOfBlocks()):
            g = mb.GetBlock(b)
            d = {"points": vtk_to_numpy(g.GetPoints().GetData()).astype(float)}
            cells = [[g.GetCell(c).GetPointId(j) for j in range(g.GetCell(c).GetNumberOfPoints())]
                     for c in range(g.GetNumberOfCells())]
            d["cells"] = np.array(cells)
            for data in (g.GetPointData(), g.GetCellData()):
                for i in range(data.GetNumberOfArrays()):
                    d[data.GetArrayName(i)] = vtk_to_numpy(data.GetArray(i))
            grids[mb.GetMetaData(b).Get(mb.NAME())] = d
        out.append((t, grids))
    return out


def shaft_axis(q):
    """Body z axis in the world for quaternions (N, 4) w, x, y, z: R(q) e_z."""
    w, x, y, z = np.asarray(q, float).T
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)


def walled_model(n=7):
    """Spheres and rods in a cylinder on a floor with a gate disc, a tetrahedron mesh and a coil."""
    rng = np.random.default_rng(3)
    pos = np.column_stack([rng.uniform(-0.01, 0.01, (n, 2)), rng.uniform(0.01, 0.03, n)])
    hs = np.where(np.arange(n) % 2 == 0, 0.0, 0.003)
    parts = Particles(position=pos, radius=np.full(n, 0.002), half_shaft=hs, density=2500.0,
                      species=(np.arange(n) % 3).astype(np.int32), tag=np.arange(n, dtype=np.int32) * 10)
    tet = Mesh(np.array([[0.0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]]) + [0.05, 0, 0],
               np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]), name="tet")
    coil = Coil(origin=(-0.02, 0.0, 0.02), axis=(1.0, 0.0, 0.0), coil_radius=0.005, pitch=0.004, length=0.02,
                wire_radius=0.0005)
    return make_model(parts, planes=[Plane((0, 0, 0), (0, 0, 1), True, "floor"),
                                     Plane((0.02, 0, 0.01), (-1, 0, 0), False, "gate", extent=0.004)],
                      cylinder=Cylinder((0.0, 0.0), 0.02), meshes=[tet], coils=[coil],
                      domain=((-0.03, -0.03, -0.01), (0.07, 0.03, 0.05)))


def random_state(rng, n, t):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return dict(time=t, position=rng.normal(size=(n, 3)), orientation=q, velocity=rng.normal(size=(n, 3)),
                angular_velocity=rng.normal(size=(n, 3)), alive=rng.random(n) > 0.3,
                container_offset=rng.normal(size=3) * 1e-3)


def check_against_file(path, frames):
    with h5py.File(path, "r") as f:
        t = f["frames/time"][()]
        assert len(frames) == len(t)
        p = {k: f["particles"][k][()] for k in f["particles"]}
        for k, (tk, g) in enumerate(frames):
            assert tk == pytest.approx(t[k], rel=1e-12)
            d = g["particles"]
            fr = {name: f["frames"][name][k] for name in ("position", "orientation", "velocity", "angular_velocity",
                                                            "alive")}
            np.testing.assert_array_equal(d["points"], fr["position"])
            for name in ("velocity", "angular_velocity"):
                np.testing.assert_array_equal(d[name], fr[name])
            np.testing.assert_array_equal(d["alive"].astype(bool), fr["alive"])
            for name in ("species", "tag", "radius", "half_shaft", "mass"):
                np.testing.assert_array_equal(d[name], p[name])
            assert len(d["cells"]) == len(p["mass"])        # one vertex cell per particle
            np.testing.assert_allclose(d["glyph_size"], np.column_stack(
                [2 * (p["half_shaft"] + p["radius"]), 2 * p["radius"], 2 * p["radius"]]), rtol=1e-6)
            if np.any(p["half_shaft"] > 0):        # f32 quaternions: the reader evaluates in their precision
                np.testing.assert_allclose(d["shaft_axis"], shaft_axis(fr["orientation"]), atol=1e-6)
                np.testing.assert_allclose(d["shaft_length"], 2 * p["half_shaft"], rtol=1e-6)
            walls = f["walls"]
            np.testing.assert_allclose(g["walls"]["points"], walls["points"][()])
            np.testing.assert_array_equal(g["walls"]["cells"], walls["triangles"][()])
            np.testing.assert_array_equal(g["walls"]["wall"], walls["triangle_wall"][()])
            np.testing.assert_array_equal(g["coils"]["cells"], walls["lines"][()])


def test_sidecar_follows_every_frame_and_reads_back_as_the_file(tmp_path):
    m = walled_model()
    n = m.particles.n
    path = str(tmp_path / "run.h5")
    w = RunWriter(path, scene="test", preset=None, config={}, particles=m.particles, walls=wall_geometry(m))
    w.begin_swmr()
    rng = np.random.default_rng(0)
    for k in range(4):
        w.write_frame(random_state(rng, n, 0.01 * k))
        w.f.flush()
        with open(sidecar_path(path)) as fh:                 # the sidecar of a run still going
            assert fh.read().count("<Time ") == k + 1
    w.close()
    frames = read_xdmf(sidecar_path(path))
    check_against_file(path, frames)
    # the sidecar written by export equals the one written with the run
    before = open(sidecar_path(path)).read()
    assert main(["export", path, "--xdmf"]) == 0
    assert open(sidecar_path(path)).read() == before


def test_sidecar_written_while_the_file_is_open_lists_only_flushed_frames(tmp_path):
    """The run's own appender: after k frames the sidecar lists k frames, each of them the file's
    (read while the writer still holds the file, through a copy with its open mark cleared)."""
    import shutil

    from taichi_dem.io.superblock import clear_open_mark

    m = walled_model(5)
    path = str(tmp_path / "live.h5")
    w = RunWriter(path, scene="test", preset=None, config={}, particles=m.particles, walls=wall_geometry(m))
    w.begin_swmr()
    rng = np.random.default_rng(1)
    for k in range(3):
        w.write_frame(random_state(rng, m.particles.n, 0.5 * k))
    d = tmp_path / "copy"
    d.mkdir()
    shutil.copy(path, d / "live.h5")
    shutil.copy(sidecar_path(path), d / "live.xdmf")
    w.close()
    clear_open_mark(str(d / "live.h5"))
    check_against_file(str(d / "live.h5"), read_xdmf(d / "live.xdmf"))


def test_export_of_a_file_without_walls_draws_the_container_outline(tmp_path, capsys):
    p = Particles(position=np.array([[0.5, 0.5, 0.5]]), radius=np.array([0.1]), half_shaft=0.0, density=1.0,
                  species=0)
    path = str(tmp_path / "old.h5")
    w = RunWriter(path, scene="t", preset=None, config={}, particles=p, xdmf=False,
                  meta=dict(container={"box": [0, 1, 0, 2, 0, 3]}))
    w.write_frame(random_state(np.random.default_rng(2), 1, 0.0))
    w.close()
    assert main(["export", path, "--xdmf", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["frames"] == 1
    grids = read_xdmf(sidecar_path(path))[0][1]
    with h5py.File(path, "r") as f:            # one particle: no function arrays, the rest as ever
        np.testing.assert_array_equal(grids["particles"]["points"], f["frames/position"][0])
    g = grids["outline"]
    seg = g["points"][g["cells"]]                          # 12 box edges, of lengths 1, 2, 3 four times each
    lengths = np.sort(np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1))
    np.testing.assert_allclose(lengths, np.repeat([1.0, 2.0, 3.0], 4))


@pytest.mark.parametrize("argv, msg", [(["export", "RUN"], "--xdmf"), (["export", "RUN", "--xdmf"], "no such")])
def test_export_bad_input_is_one_line(argv, msg, tmp_path, capsys):
    argv = [str(tmp_path / "x.h5") if a == "RUN" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0]


def polygon_area(p):
    c = p.mean(axis=0)
    return 0.5 * np.linalg.norm(sum(np.cross(p[i] - c, p[(i + 1) % len(p)] - c) for i in range(len(p))))


def test_plane_cut_through_the_box():
    lo, hi = np.zeros(3), np.ones(3)
    # x + y + z = 1.5 cuts the unit cube in a regular hexagon of side sqrt(2)/2: area 3 sqrt(3) / 4
    hexagon = plane_polygon((0.5, 0.5, 0.5), (1, 1, 1), lo, hi)
    assert len(hexagon) == 6 and polygon_area(hexagon) == pytest.approx(3 * math.sqrt(3) / 4, rel=1e-12)
    np.testing.assert_allclose(hexagon.sum(axis=1), 1.5)
    # a face of the box is the face itself; a plane past the box cuts nothing
    face = plane_polygon((0, 0, 0), (0, 0, 1), lo, np.array([2.0, 3.0, 1.0]))
    assert len(face) == 4 and polygon_area(face) == pytest.approx(6.0)
    assert len(plane_polygon((0, 0, 5), (0, 0, 1), lo, hi)) == 0


def test_wall_geometry_of_every_kind():
    m = walled_model()
    g = wall_geometry(m)
    assert g["names"] == ["floor", "gate", "cylinder", "tet", "coil"]
    P, T, tw = g["points"], g["triangles"], g["triangle_wall"]
    area = {}
    for k, name in enumerate(g["names"][:4]):
        tri = P[T[tw == k]]
        area[name] = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    assert area["floor"] == pytest.approx(0.10 * 0.06)            # the domain's floor: 0.10 m x 0.06 m
    assert area["gate"] == pytest.approx(math.pi * 0.004 ** 2, rel=2e-3)   # the 96-gon of the disc
    assert area["cylinder"] == pytest.approx(2 * math.pi * 0.02 * 0.06, rel=2e-3)   # side, z from -0.01 to 0.05
    assert area["tet"] == pytest.approx(0.01 ** 2 * (1.5 + math.sqrt(3) / 2))
    gate = P[np.unique(T[tw == 1])]
    np.testing.assert_allclose(np.linalg.norm(gate - [0.02, 0, 0.01], axis=1), 0.004)
    # the coil: a helix of radius 0.005 about the x axis through (y, z) = (0, 0.02), 0.02 m long
    c = P[np.unique(g["lines"])]
    np.testing.assert_allclose(np.hypot(c[:, 1], c[:, 2] - 0.02), 0.005, atol=1e-12)
    assert c[:, 0].min() == pytest.approx(-0.02) and c[:, 0].max() == pytest.approx(0.0)
    assert isinstance(m, Model)
