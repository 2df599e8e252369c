"""Runs from a case file (issue 19): `run --config case.toml` checks the file as the flags are checked
(one line, exit 2, before compiling), the run file keeps its definition, and `show RUN.h5 --config`
prints a case file that reruns it to the same frames."""
import json
import tomllib

import h5py
import numpy as np
import pytest

from taichi_dem.app.cli import build_parser, main
from taichi_dem.app.runconfig import apply_config, load_config


@pytest.mark.parametrize("text, msg", [
    ('scene = 3', "scene = 3 must be a scene name"),
    ('scenes = "impact"', "unknown key 'scenes'"),
    ('scene = "impact"\nduration = -1', "--duration -1.0 must be a positive number"),
    ('scene = "impact"\nduration = true', "duration = true must be a number of seconds"),
    ('scene = "impact"\narch = "tpu"', "must be one of cpu, cuda, vulkan"),
    ('scene = "impact"\nseed = 1.5', "seed = 1.5 must be a whole number"),
    ('scene = "impact"\n[set]\nrestitutio = 0.5', "unknown parameter 'restitutio' (did you mean restitution?)"),
    ('scene = "impact"\n[set]\nrestitution = 2.0', "restitution"),
    ('scene = "impact"\nset = 1', "'set' must be a table"),
    ('scene = "nope"', "nope"),
    ('scene = [', "not valid TOML"),
])
def test_bad_case_files_are_one_line(text, msg, tmp_path, capsys):
    case = tmp_path / "case.toml"
    case.write_text(text + "\n")
    assert main(["run", "--config", str(case), "--out", str(tmp_path / "r.h5")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("taichi-dem: error:") and msg in err[0], err
    assert not (tmp_path / "r.h5").exists() and not (tmp_path / "r.h5.part").exists()


def test_missing_case_file_and_resume_with_config(tmp_path, capsys):
    assert main(["run", "--config", str(tmp_path / "none.toml")]) == 2
    assert "no such file" in capsys.readouterr().err
    (tmp_path / "c.toml").write_text('scene = "impact"\n')
    (tmp_path / "r.h5").write_bytes(b"")
    assert main(["run", "--resume", str(tmp_path / "r.h5"), "--config", str(tmp_path / "c.toml")]) == 2
    assert "give no --config" in capsys.readouterr().err


def test_flags_on_the_command_line_win_over_the_file(tmp_path):
    case = tmp_path / "c.toml"
    case.write_text('scene = "bed"\npreset = "quick"\nseed = 4\nduration = 0.5\n[set]\nsettle_time = 0.1\n')
    p = build_parser()
    args = p.parse_args(["run", "--seed", "9", "--set", "settle_time=0.2", "--config", str(case)])
    apply_config(args, load_config(str(case)), vars(p.parse_args(["run"])))
    assert (args.scene, args.preset, args.seed, args.duration) == ("bed", "quick", 9, 0.5)
    assert args.set == ["settle_time=0.1", "settle_time=0.2"]          # the command line's comes last: it wins


def test_show_config_reruns_the_same_run(tmp_path, capsys):
    case = tmp_path / "case.toml"
    case.write_text('scene = "impact"\npreset = "quick"\nframes-every = 0.0005\nseed = 3\n'
                    '[set]\nrestitution = 0.8\nstart_gap = 0.002\n')
    r1, r2 = tmp_path / "r1.h5", tmp_path / "r2.h5"
    assert main(["run", "--config", str(case), "--out", str(r1), "--quiet", "--json"]) == 0
    res1 = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert main(["show", str(r1), "--config"]) == 0
    text = capsys.readouterr().out
    cfg = tomllib.loads(text)
    assert (cfg["scene"], cfg["preset"], cfg["seed"], cfg["frames_every"]) == ("impact", "quick", 3, 0.0005)
    assert cfg["set"] == {"restitution": 0.8, "start_gap": 0.002} and "out" not in cfg
    (tmp_path / "again.toml").write_text(text)
    assert main(["run", "--config", str(tmp_path / "again.toml"), "--out", str(r2), "--quiet", "--json"]) == 0
    res2 = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    with h5py.File(r1, "r") as a, h5py.File(r2, "r") as b:
        assert a.attrs["config"] == b.attrs["config"]
        assert a["frames/time"].shape[0] >= 3
        for name in ("time", "position", "velocity", "angular_velocity", "orientation", "alive"):
            np.testing.assert_array_equal(a["frames"][name][()], b["frames"][name][()])
    for k in ("n_particles", "steps", "sim_time", "rebound_velocity", "restitution"):
        if k in res1:
            assert res1[k] == res2[k], k
    assert res1["steps"] > 0
