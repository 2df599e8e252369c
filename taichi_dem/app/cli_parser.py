"""The ``taichi-dem`` command line's parser: every subcommand and its options (:func:`build_parser`),
and the commands handed whole to another module with their own parser (:data:`DELEGATED`). What each
command does is in :mod:`.cli` (``cmd_*``) and the modules it calls."""
from __future__ import annotations

import argparse

from .picture_args import add_picture_args


def _delegate(module: str, func: str):
    def run(argv) -> int:
        import importlib

        return importlib.import_module(module).__getattribute__(func)(argv)
    return run


DELEGATED = {
    "render": ("taichi_dem.app.commands", "cli_render", "render one frame of a run file as a PNG"),
    "view": ("taichi_dem.app.commands", "cli_view", "interactive window replaying a run (needs a display)"),
    "profile": ("taichi_dem.app.commands", "cli_profile", "surface profile z(x) of a side-view image"),
    "rod-angle": ("taichi_dem.app.commands", "cli_rod_angle", "mean rod angle with the horizontal from an image"),
    "convergence": ("taichi_dem.app.convergence_cli", "cli_convergence", "observables' error against run time at dt = t_c/n"),
}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="taichi-dem", description="DEM of spheres and spherocylinders in Taichi "
                                "(after Ramaioli 2008). Run 'taichi-dem COMMAND -h' for a command's options.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.add_parser("list", help="list the scenes")
    s = sub.add_parser("show", help="every parameter of a scene with unit, default and range; "
                       "of a run file with --config: the TOML that reruns it")
    s.add_argument("scene", help="scene name, or a run file (with --config)")
    s.add_argument("--config", action="store_true", help="with a run file: print its definition as a case file "
                   "for 'run --config'")
    s.add_argument("--json", action="store_true")
    r = sub.add_parser("run", help="run a scene headless, writing an HDF5 run file")
    r.add_argument("scene", nargs="?", default=None, help="scene name (not with --resume)")
    r.add_argument("--config", default=None, metavar="CASE.toml",
                   help="take scene, preset, [set] values, duration and output options from a TOML file "
                        "(flags given here win; docs/config.md)")
    r.add_argument("--resume", default=None, metavar="RUN.h5",
                   help="continue this run file from its last checkpoint (by default to its original end; "
                        "--duration S: for S more seconds)")
    r.add_argument("--checkpoint-every", type=float, default=None, metavar="S",
                   help="simulated seconds between checkpoints (default: a tenth of the duration; always at exit)")
    r.add_argument("--preset", default=None, help="named parameter set (see 'show SCENE')")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter (repeatable; of two --set for one KEY the last wins)")
    r.add_argument("--duration", type=float, default=None, help="simulated time in s (default: the scene's)")
    r.add_argument("--out", default=None, help="HDF5 run file (default runs/SCENE-PRESET.h5, or -2, -3, ... "
                   "when taken; an existing --out is replaced only with --overwrite)")
    r.add_argument("--frames-every", type=float, default=None, help="seconds between frames")
    r.add_argument("--image", default=None, help="also render the last frame's side view to this PNG")
    r.add_argument("--render-every", type=float, default=None, metavar="S",
                   help="write a side view every S simulated seconds to renders/RUN/ (RUN: the run file's name)")
    r.add_argument("--color", default="species", choices=("species", "tag", "speed"), help="colours of --image")
    add_picture_args(r, "--image")
    r.add_argument("--arch", default="cpu", choices=("cpu", "cuda", "vulkan"))
    r.add_argument("--precision", default="f32", choices=("f32", "f64"))
    r.add_argument("--threads", type=int, default=None, help="CPU threads (default: all cores)")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--overwrite", action="store_true",
                   help="replace an existing output file (and an earlier --render-every sequence)")
    r.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    r.add_argument("--quiet", action="store_true", help="no progress line")
    b = sub.add_parser("bench", help="particle-steps/s on the shared 'bed' benchmark")
    b.add_argument("--settle", type=int, default=20000, help="pouring steps (as run_peers.sh)")
    b.add_argument("--shake", type=int, default=20000, help="shaking steps")
    b.add_argument("--arch", default="cpu", choices=("cpu", "cuda", "vulkan"))
    b.add_argument("--precision", default="f32", choices=("f32", "f64"))
    b.add_argument("--threads", type=int, default=None)
    b.add_argument("--steps-per-launch", type=int, default=None, help="use the launch path (GPU style: two parallel loops a step) with this many steps fused per kernel call, instead of the CPU persistent kernel")
    b.add_argument("--rod-feature", action="store_true", help="compile the rod code paths although unused")
    b.add_argument("--n", type=int, default=None,
                   help="a dense cube of about N spheres (the bed's) for --steps steps, instead of the peers' bed")
    b.add_argument("--layers", type=int, default=None,
                   help="with --n: a square bed this many layers deep instead of a cube (beds of any N land alike)")
    b.add_argument("--scene", default=None, help="a scene's preset (--preset, default quick) for --steps steps")
    b.add_argument("--preset", default=None, help="with --scene")
    b.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="with --scene: a parameter of the scene (repeatable), as for run")
    b.add_argument("--steps", type=int, default=None, help="timed steps with --n or --scene (default 1000)")
    b.add_argument("--warmup", type=int, default=1000, help="untimed steps before them (after the compile)")
    b.add_argument("--profile", action="store_true",
                   help="with --n or --scene: the time of each phase of a step (pair pass, motion pass, rebuilds, "
                   "host), each phase its own kernel on the launch path")
    b.add_argument("--json", action="store_true")
    i = sub.add_parser("ibbm", help="inelastic bouncing ball model (thesis Fig 3.9)")
    i.add_argument("--gamma", type=float, required=True, help="peak acceleration Gamma in g")
    i.add_argument("--json", action="store_true")
    a = sub.add_parser("analyze", help="the scene's metrics of a run file, with time-series plots")
    a.add_argument("run", nargs="+", help="run file; several: repeated runs of one configuration (with --window) "
                   "or rods_periodic runs (with --phase-diagram)")
    a.add_argument("--window", nargs=2, type=float, metavar=("T0", "T1"),
                   help="mean of every series over T0 < t <= T1 (s); with several runs, the ensemble mean, "
                   "standard deviation and standard error over them")
    a.add_argument("--phase-diagram", metavar="PNG", help="rods_periodic runs: the phase diagram of Fig 3.13 "
                   "(peak fluctuant energy over U_R and U_V, coloured by VOR) into PNG")
    a.add_argument("--doses", metavar="PNG", help="canister runs: their doses against the normalised poured mass "
                   "in one plot (thesis Fig 5.11)")
    a.add_argument("--json", action="store_true")
    a.add_argument("--no-plots", action="store_true")
    rp = sub.add_parser("repair", help="make a run file left by a killed run open in every tool (h5py, h5dump, "
                        "ParaView): clear its open-for-write mark, drop unfinished frames")
    rp.add_argument("run", help="HDF5 run file (of a run no longer running)")
    rp.add_argument("--json", action="store_true")
    e = sub.add_parser("export", help="files other tools read: the XDMF sidecar of a run file (ParaView, VisIt), "
                       "VTK XML frames (.vtu/.pvd)")
    e.add_argument("run", help="HDF5 run file")
    e.add_argument("--xdmf", action="store_true", help="write RUN.xdmf beside RUN.h5, pointing into its datasets")
    e.add_argument("--out", default=None, help="the sidecar's path (default: RUN.xdmf beside the run file)")
    e.add_argument("--vtk", default=None, metavar="DIR",
                   help="write the frames as VTK XML files: DIR/RUN_KKKKK.vtu and DIR/RUN.pvd (a copy of the data)")
    e.add_argument("--every", type=int, default=1, help="with --vtk: every K-th frame (default 1)")
    e.add_argument("--json", action="store_true")
    from .sweep import add_parser as add_sweep_parser

    add_sweep_parser(sub)
    for name, (_, _, help_) in DELEGATED.items():
        sub.add_parser(name, help=help_, add_help=False)
    return p
