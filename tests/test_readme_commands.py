"""The README's quick start and command-line block, as a newcomer types them, twice in a row in a fresh
folder: exit 0 wherever the files a line names exist (exit 2 and one line where they cannot: runs of
other scenes, a photograph, no display; the case file of `run --config` is written first, as
docs/config.md shows), and every --json output is one JSON object (json.loads(stdout)).

The heavy lines run on small inputs (SMALLER: the quick start's bed 0.05 s, the peers' 11 232-sphere
bed becomes the quick bed for 0.03 s, the rod sequence 0.04 s, bench and convergence few steps);
placeholders take concrete values. The second pass leaves out the lines that write nothing. Even so the
whole block takes 3-6 minutes on 2 cores (compiles of six scenes and precisions): it is marked slow; the
lines that simulate nothing run in the default suite (about 20 s)."""
import json
import os
import re
import shlex
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

SMALLER = {   # README text -> what the test runs instead
    "--image renders/bed.png --overwrite": "--image renders/bed.png --overwrite --duration 0.05",
    "--preset peers": "--preset quick --set settle_time=0.02 --set shake_time=0.01",
    "run rods_box --preset quick --render-every 0.05": "run rods_box --preset quick --render-every 0.02 "
                                                       "--duration 0.04",
    "profile IMAGE.png [--json]": "profile renders/bed.png --json",
    "rod-angle IMAGE.png [--expected 64] [--json]": "rod-angle renders/rods_box-quick/frame_00002.png "
                                                    "--expected 64 --json",
    "bench [--settle N] [--shake N] [--json]": "bench --settle 200 --shake 200 --json",
    "bench --n 100000 --steps 500": "bench --n 216 --steps 20 --warmup 50",
    "--preset Sim4_3g --profile": "--preset quick --profile --steps 50 --warmup 10",
    "--seeds 0-4 --grid friction=0.3,0.5 --out runs/mu": "--seeds 0-1 --grid friction=0.3,0.5 --duration 0.02 "
                                                         "--workers 2 --out runs/mu",
    "--table 3.2 --seeds 0-4 --out runs/t32": "--table 3.2 --preset Sim4_3g --preset Sim11_3g --duration 0.06 "
                                              "--out runs/t32",
    "convergence impact [--json] [--out PNG]": "convergence impact --ns 10,20 --precisions f64 --json "
                                               "--out conv.png",
}
WRITERS = ("run", "render", "analyze", "convergence", "export", "repair", "sweep")   # the commands that write files
NO_INPUT = (" rp1.h5", " s0.h5", " photo.jpg", "taichi-dem view ")   # a newcomer lacks these: exit 2
# the case file of `run --config case.toml`, as a newcomer writes it after docs/config.md (a preset, so
# that its runs are named apart from `run impact`'s: runs/impact-quick.h5, then -2)
CASE_TOML = """scene = "impact"
preset = "quick"
seed = 3

[set]
restitution = 0.8
"""


def readme_commands():
    """The `taichi-dem ...` lines of the quick start (its first, the run) and of the command-line block,
    comments cut, SMALLER applied."""
    text = open(os.path.join(ROOT, "README.md")).read()
    quick = text.split("## Quick start", 1)[1].split("```", 2)[1]
    block = text.split("Command line (`taichi-dem --help`", 1)[1].split("```", 2)[1]
    lines = [ln.split("&&", 1)[1] for ln in quick.splitlines() if "&& taichi-dem " in ln]
    lines += block.splitlines()
    out = []
    for ln in lines:
        ln = re.sub(r"\s+#.*$", "", ln).strip()
        if ln.startswith("taichi-dem "):
            for a, b in SMALLER.items():
                ln = ln.replace(a, b)
            out.append(ln)
    return out


def test_the_block_is_what_the_test_runs():
    cmds = readme_commands()
    assert len(cmds) >= 18 and cmds[0].startswith("taichi-dem run bed --preset quick --out runs/bed.h5")
    assert not any("[" in c or "IMAGE" in c or "peers" in c for c in cmds), cmds
    assert sum("--json" in c for c in cmds) >= 6


def simulates(cmd: str) -> bool:
    """Whether a line steps or builds a scene (or reads a run file one wrote): the slow part."""
    reads_a_run = ".h5" in cmd and not any(s in cmd for s in NO_INPUT)
    return cmd.split()[1] in ("run", "render", "bench", "convergence", "profile", "rod-angle", "sweep") or reads_a_run


def run_line(cmd: str, cwd, attempt: int = 1):
    """Run one README line as the newcomer's shell would (no display) and check what the README
    promises: its exit code, one line on stderr for a refusal, --json: stdout is one JSON object."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["TAICHI_DEM_THREADS"] = "1"
    argv = shlex.split(cmd)[1:]
    p = subprocess.run([sys.executable, "-m", "taichi_dem", *argv], cwd=cwd, env=env,
                       capture_output=True, text=True, timeout=300)
    want = 2 if any(s in cmd for s in NO_INPUT) else 0
    assert p.returncode == want, f"pass {attempt}: {cmd}: exit {p.returncode}\n{p.stderr[-2000:]}"
    if want == 2:
        assert len(p.stderr.strip().splitlines()) == 1, (cmd, p.stderr)
    if "--json" in argv:
        obj = json.loads(p.stdout)                       # the whole stdout, nothing else
        assert isinstance(obj, dict), cmd
    assert "TI_LOG_LEVEL" not in p.stderr and "[Taichi]" not in p.stdout, cmd
    assert "Traceback" not in p.stderr, (cmd, p.stderr)
    return p


def test_readme_lines_that_simulate_nothing(tmp_path):
    cmds = [c for c in readme_commands() if not simulates(c)]
    assert len(cmds) >= 6 and any("--json" in c for c in cmds)
    for cmd in cmds:
        run_line(cmd, tmp_path)


@pytest.mark.slow
def test_readme_block_runs_twice(tmp_path):
    (tmp_path / "case.toml").write_text(CASE_TOML)
    for attempt in (1, 2):
        for cmd in readme_commands():
            if attempt == 2 and cmd.split()[1] not in WRITERS:
                continue                                   # writes nothing: the same the second time
            run_line(cmd, tmp_path, attempt)
    # the second pass wrote beside the first: nothing replaced that was not asked to be
    assert (tmp_path / "runs" / "impact.h5").exists() and (tmp_path / "runs" / "impact-2.h5").exists()
    assert (tmp_path / "runs" / "impact-quick-2.h5").exists()          # run --config case.toml, twice
    assert (tmp_path / "runs" / "bed.xdmf").exists()
    assert (tmp_path / "renders" / "rods_box-quick-2" / "frame_00002.png").exists()
