"""VTK XML export (taichi-dem export RUN.h5 --vtk DIR): read back with VTK's own XML reader, each frame
holds the run file's live particles with their arrays, and the .pvd lists the frames at their times."""
import json
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from taichi_dem.app.cli import main
from taichi_dem.io import RunWriter
from taichi_dem.io.walls import wall_geometry

from test_xdmf import random_state, shaft_axis, walled_model

vtk_xml = pytest.importorskip("vtkmodules.vtkIOXML", reason="VTK (pip install vtk) has the XML reader")


def read_vtu(path):
    from vtkmodules.util.numpy_support import vtk_to_numpy

    r = vtk_xml.vtkXMLUnstructuredGridReader()
    r.SetFileName(str(path))
    r.Update()
    g = r.GetOutput()
    d = {"points": vtk_to_numpy(g.GetPoints().GetData()) if g.GetNumberOfPoints() else np.zeros((0, 3)),
         "cell_types": np.array([g.GetCellType(c) for c in range(g.GetNumberOfCells())]),
         "cell_points": np.array([g.GetCell(c).GetPointId(0) for c in range(g.GetNumberOfCells())])}
    pd = g.GetPointData()
    for i in range(pd.GetNumberOfArrays()):
        d[pd.GetArrayName(i)] = vtk_to_numpy(pd.GetArray(i))
    return d


def written_run(tmp_path, frames=4):
    m = walled_model(9)
    path = str(tmp_path / "run.h5")
    w = RunWriter(path, scene="test", preset=None, config={}, particles=m.particles, walls=wall_geometry(m))
    w.begin_swmr()
    rng = np.random.default_rng(1)
    for k in range(frames):
        w.write_frame(random_state(rng, m.particles.n, 0.01 * k + 0.003))
    w.close()
    return path


def test_vtu_frames_read_back_as_the_run_file(tmp_path, capsys):
    path = written_run(tmp_path)
    out = tmp_path / "vtk"
    assert main(["export", path, "--vtk", str(out), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["vtk_frames"] == 4 and "xdmf" not in rep
    sets = ET.parse(rep["pvd"]).getroot().find("Collection").findall("DataSet")
    with h5py.File(path, "r") as f:
        t = f["frames/time"][()]
        p = {k: f["particles"][k][()] for k in f["particles"]}
        assert [float(s.get("timestep")) for s in sets] == list(t)          # exact: repr of the float
        partial = 0
        for k, s in enumerate(sets):
            d = read_vtu(out / s.get("file"))
            live = f["frames/alive"][k]
            ids = np.nonzero(live)[0]
            partial += len(ids) < len(live)
            np.testing.assert_array_equal(d["id"], ids)
            np.testing.assert_array_equal(d["points"], f["frames/position"][k][live])
            assert np.all(d["cell_types"] == 1) and np.array_equal(d["cell_points"], np.arange(len(ids)))
            for name in ("velocity", "angular_velocity"):
                np.testing.assert_array_equal(d[name], f["frames"][name][k][live])
            for name in ("species", "tag", "radius", "half_shaft", "mass"):
                np.testing.assert_array_equal(d[name], p[name][live])
            np.testing.assert_allclose(d["glyph_size"][:, 0], 2 * (p["half_shaft"] + p["radius"])[live], rtol=1e-6)
            np.testing.assert_allclose(d["shaft_axis"], shaft_axis(f["frames/orientation"][k][live]), atol=1e-6)
            np.testing.assert_allclose(d["shaft_length"], 2 * p["half_shaft"][live], rtol=1e-6)
        assert partial >= 2                                                   # frames with particles gone


def test_vtk_every_and_refusals(tmp_path, capsys):
    path = written_run(tmp_path, frames=5)
    out = tmp_path / "sparse"
    assert main(["export", path, "--vtk", str(out), "--every", "2", "--xdmf", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["vtk_frames"] == 3 and rep["frames"] == 5
    times = [float(s.get("timestep")) for s in ET.parse(rep["pvd"]).getroot().iter("DataSet")]
    with h5py.File(path, "r") as f:
        assert times == list(f["frames/time"][::2])
    (tmp_path / "afile").write_text("x")
    for args, words in ((["--vtk", str(tmp_path / "afile")], "not a folder"),
                        (["--vtk", str(out), "--every", "0"], "--every 0"), ([], "say what to write")):
        assert main(["export", path, *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err
