"""Window means and ensembles over seeds (analysis.series, ``taichi-dem analyze --window``), on hand-made
series and hand-made run files whose means are known exactly."""
import json

import h5py
import numpy as np
import pytest

from taichi_dem.analysis.series import ensemble_summary, window_mean
from taichi_dem.app.cli import main as cli_main


def test_window_mean_takes_the_samples_in_the_half_open_window():
    t = np.arange(0.0, 10.5, 0.5)
    y = 3.0 * t                          # mean of 3 t over t in {5.5, 6, ..., 8}: 3 * 6.75
    assert window_mean(t, y, 5.0, 8.0) == pytest.approx(3.0 * 6.75, rel=1e-12)
    assert window_mean(t, y, 4.9, 5.0) == pytest.approx(15.0)   # t1 is inside, t0 is not
    two = window_mean(t, np.stack([y, -y], axis=1), 5.0, 8.0)
    assert two == pytest.approx([20.25, -20.25])


@pytest.mark.parametrize("t0, t1, match", [(6.0, 6.0, "empty"), (7.0, 6.0, "empty"), (10.2, 11.0, "no sample")])
def test_window_mean_refuses_an_empty_window(t0, t1, match):
    t = np.arange(0.0, 10.5, 0.5)
    with pytest.raises(ValueError, match=match):
        window_mean(t, t, t0, t1)


def test_ensemble_summary_is_the_sample_statistics():
    s = ensemble_summary([50.0, 54.0, 58.0])
    assert s["n"] == 3 and s["mean"] == pytest.approx(54.0)
    assert s["std"] == pytest.approx(4.0)                 # sqrt((16 + 0 + 16) / 2)
    assert s["sem"] == pytest.approx(4.0 / np.sqrt(3))
    assert (s["min"], s["max"]) == (50.0, 58.0)
    assert np.isnan(ensemble_summary([1.0])["std"])
    with pytest.raises(ValueError):
        ensemble_summary([])


def _run_file(path, seed, offset, config=None, scene="rods_periodic", t_end=100.0):
    """A run file as the runner writes it, with series angle = offset + t / 10 sampled every 2 s."""
    t = np.arange(0.0, t_end + 1e-9, 2.0)
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "taichi-dem/1"
        f.attrs["scene"] = scene
        f.attrs["seed"] = np.int64(seed)
        f.attrs["config"] = json.dumps(config or {"length": 0.023, "friction": 0.75})
        f.attrs["result"] = json.dumps({"scene": scene, "seed": seed, "sim_time": t_end})
        g = f.create_group("series")
        g["time"] = t
        g["angle"] = offset + t / 10.0
    return str(path)


def _json(capsys):
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_analyze_window_of_one_run(tmp_path, capsys):
    p = _run_file(tmp_path / "a.h5", 0, 40.0)
    assert cli_main(["analyze", p, "--window", "50", "100", "--json", "--no-plots"]) == 0
    m = _json(capsys)
    assert m["window"] == [50.0, 100.0]
    assert m["angle_mean"] == pytest.approx(40.0 + 7.6)      # t = 52 ... 100: mean 76 s
    assert m["angle_final"] == pytest.approx(50.0)


def test_analyze_ensemble_over_seeds(tmp_path, capsys):
    paths = [_run_file(tmp_path / f"s{k}.h5", k, off) for k, off in enumerate((40.0, 44.0, 48.0))]
    assert cli_main(["analyze", *paths, "--window", "50", "100", "--json"]) == 0
    e = _json(capsys)
    assert e["seeds"] == [0, 1, 2]
    assert [r["angle_mean"] for r in e["runs"]] == pytest.approx([47.6, 51.6, 55.6])
    s = e["ensemble"]["angle"]
    assert s["mean"] == pytest.approx(51.6) and s["std"] == pytest.approx(4.0)
    assert s["sem"] == pytest.approx(4.0 / np.sqrt(3))


def test_analyze_ensemble_refuses_what_is_not_one_configuration(tmp_path, capsys):
    a = _run_file(tmp_path / "a.h5", 0, 40.0)
    other = _run_file(tmp_path / "b.h5", 1, 40.0, config={"length": 0.0115, "friction": 0.75})
    short = _run_file(tmp_path / "c.h5", 2, 40.0, t_end=60.0)
    scene = _run_file(tmp_path / "d.h5", 3, 40.0, scene="rods_box")
    capsys.readouterr()
    assert cli_main(["analyze", a, other, "--window", "50", "100"]) == 2
    assert "differ in length" in capsys.readouterr().err
    assert cli_main(["analyze", a, short, "--window", "50", "100"]) == 2
    assert "ends at 60 s" in capsys.readouterr().err
    assert cli_main(["analyze", a, scene, "--window", "50", "100"]) == 2
    assert "rods_box run" in capsys.readouterr().err
    assert cli_main(["analyze", a, a]) == 2                       # several runs need a window
    assert "--window" in capsys.readouterr().err
    assert cli_main(["analyze", a, "--window", "80", "60"]) == 2
    assert "T1 must exceed T0" in capsys.readouterr().err
    assert cli_main(["analyze", a, "--window", "50", "100", "--phase-diagram", str(tmp_path / "p.png")]) == 2
    assert "do not combine" in capsys.readouterr().err
    assert cli_main(["analyze", a, str(tmp_path / "missing.h5"), "--window", "50", "100"]) == 2
    assert "no such run file" in capsys.readouterr().err
