"""The commands that read files and draw or measure: ``render``, ``view``, ``profile``, ``rod-angle``.

Each ``cli_*`` takes the argument list after the command name and returns the exit code: 0, or 2
with one line on stderr for bad input (a missing file, a bad option, an image without material).
The work is done in :mod:`taichi_dem.render` and :mod:`analysis`; these functions only parse,
call and print.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from taichi_dem.analysis.imagemeta import read_meta
from taichi_dem.analysis.profile import ProfileError, profile_image, read_image, to_jsonable, write_profile_outputs
from taichi_dem.analysis.heap import heap_flanks
from taichi_dem.analysis.rod_angle import rod_angles_from_image
from taichi_dem.analysis.walls import crop, parse_roi

from ..render import VIEWS, render_run, viewer
from ..render.frames import CLI_COLOR_MODES
from .picture_args import add_picture_args, picture_kwargs


def cli_render(argv=None) -> int:
    """``taichi-dem render RUN.h5 [--frame K] [--view V] [--color C] [--width W] [--height H] --out F.png
    [--overwrite] [--framing container|material] [--time-stamp] [--scale-bar] [--color-bar] [--annotate]``.

    Returns the exit code: 0 on success, 2 on a usage error, a missing file, a bad frame index or an
    existing ``--out`` without ``--overwrite`` (one line on stderr).
    """
    p = argparse.ArgumentParser(prog="taichi-dem render",
                                description="Render one frame of a run file as a PNG with scale metadata.")
    p.add_argument("run", help="HDF5 run file written by `taichi-dem run`")
    p.add_argument("--frame", type=int, default=-1, help="frame index, negative from the end (default -1: last)")
    p.add_argument("--view", choices=list(VIEWS), default="side",
                   help="side: along +y (x right, z up); front: along -x (y right, z up); top: down -z (x, y)")
    p.add_argument("--color", choices=CLI_COLOR_MODES, default="species", help="particle colours")
    p.add_argument("--width", type=int, default=1280, help="image width in pixels")
    p.add_argument("--height", type=int, default=720, help="image height in pixels")
    p.add_argument("--out", required=True, help="output PNG (a .json sidecar is written beside it)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out (as `run` does)")
    add_picture_args(p)
    try:
        args = p.parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    if args.width < 1 or args.height < 1:
        print(f"taichi-dem render: error: image size {args.width}x{args.height} must be positive", file=sys.stderr)
        return 2
    if not os.path.isfile(args.run):   # the input first: the more useful of two errors
        print(f"taichi-dem render: error: no such run file: {args.run}", file=sys.stderr)
        return 2
    if os.path.exists(args.out) and not args.overwrite:
        print(f"taichi-dem render: error: {args.out} exists; pass --overwrite to replace it", file=sys.stderr)
        return 2
    try:
        image, meta = render_run(args.run, args.frame, args.view, args.color, args.out, args.width, args.height,
                                 **picture_kwargs(args))
    except (FileNotFoundError, IndexError, ValueError, KeyError, OSError) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else e
        print(f"taichi-dem render: error: {msg}", file=sys.stderr)
        return 2
    print(f"wrote {args.out} ({args.width}x{args.height}, {args.view} view, frame {meta['frame']}, "
          f"t = {meta['time']:.4g} s, {meta['metres_per_pixel'] * 1e3:.4g} mm/px)")
    return 0


def _parse_view(argv):
    p = _Parser(prog="taichi-dem view", description="A run file replayed, or a scene stepped (--live), in a 3-D window.")
    p.add_argument("run", nargs="?", help="HDF5 run file written by `taichi-dem run` (not with --live)")
    p.add_argument("--live", metavar="SCENE", default=None, help="step scene SCENE and draw it as it runs")
    p.add_argument("--preset", default=None, help="--live: the scene's preset")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="--live: a parameter value")
    p.add_argument("--seed", type=int, default=0, help="--live: random seed of the scene's build")
    p.add_argument("--every", type=float, default=None, metavar="S",
                   help="--live: simulated seconds stepped per drawing (default: the scene's frame interval, "
                        "at most 1/60 s)")
    p.add_argument("--out", default=None, help="--live: run file that w writes frames and checkpoints into "
                                              "(default live-SCENE.h5)")
    p.add_argument("--overwrite", action="store_true", help="--live: replace --out if it exists")
    p.add_argument("--color", choices=viewer.COLOR_CYCLE, default="species", help="initial colour mode")
    p.add_argument("--fps", type=float, default=30.0, help="advances (frames, live steps) per second at most")
    p.add_argument("--paused", action="store_true", help="start paused (n steps, space plays)")
    p.add_argument("--shots", default=".", help="folder for the screenshots p saves (default .)")
    p.add_argument("--width", type=int, default=1280)
    p.add_argument("--height", type=int, default=720)
    p.add_argument("--arch", default="cpu", help="Taichi backend (default cpu)")
    p.add_argument("--threads", type=int, default=None, help="--live: CPU threads")
    return p.parse_args(argv)


def _live_setup(args):
    """The scene, values and stepping interval of --live, checked before anything compiles."""
    from ..engine.params import ParameterError, parse_set
    from .registry import as_registry

    if args.run is not None:
        raise ParameterError("view: give a RUN.h5 or --live SCENE, not both")
    scene = as_registry(None).get(args.live)
    overrides = parse_set(args.set)
    values = scene.resolve(args.preset, overrides)
    every = args.every
    if every is None:
        wanted = scene.schedule(values) if getattr(scene, "schedule", None) is not None else {}
        every = min(wanted.get("frames_every") or 1 / 60, 1 / 60)
    if not every > 0:
        raise ParameterError(f"--every {every!r} must be > 0 s")
    out = args.out or f"live-{scene.name}.h5"
    if os.path.exists(out) and not args.overwrite:
        raise ParameterError(f"--out {out} exists; pass --overwrite to replace it")
    return scene, overrides, every, out


def cli_view(argv=None) -> int:
    """Entry point of ``taichi-dem view``; returns the exit code (2: no display, no Vulkan, bad input)."""
    from ..engine.params import ParameterError

    try:
        args = _parse_view(argv)
        if args.width < 1 or args.height < 1 or not args.fps > 0:
            raise ParameterError(f"window {args.width}x{args.height} and --fps {args.fps:g} must be positive")
        if args.live is not None:
            live = _live_setup(args)
        elif args.run is None:
            raise ParameterError("view: give a RUN.h5, or --live SCENE")
        else:
            live = None
            if not os.path.isfile(args.run):
                raise ParameterError(f"no such run file: {args.run}")
    except SystemExit as e:
        return int(e.code or 0)
    except (_ArgError, ParameterError, ValueError, OSError, KeyError) as e:
        print(f"taichi-dem view: error: {e.args[0] if e.args else e}", file=sys.stderr)
        return 2
    reason = viewer.display_problem()      # before the run file is read: no display, no reading
    if reason:
        print(f"{viewer.NEEDS} ({reason})", file=sys.stderr)
        return 2
    if not live:
        try:
            source = viewer.RunFrames(args.run)
        except (ValueError, OSError, KeyError) as e:
            print(f"taichi-dem view: error: {e.args[0] if e.args else e}", file=sys.stderr)
            return 2
    title = f"taichi-dem view {args.live if live else os.path.basename(args.run)}"
    try:
        window = viewer.open_window(title, args.width, args.height, args.arch)
    except Exception as e:  # GGUI raises RuntimeError or its own errors when Vulkan is missing
        print(f"{viewer.NEEDS} ({type(e).__name__}: {str(e).strip().splitlines()[0] if str(e).strip() else 'no detail'})",
              file=sys.stderr)
        return 2
    if live:
        from .api import Simulation
        from .live import LiveSimulation

        scene, overrides, every, out = live
        sim = Simulation(scene, args.preset, seed=args.seed, arch=args.arch, threads=args.threads, **overrides)
        source = LiveSimulation(sim, every, out, overwrite=args.overwrite)
    return viewer.run_window(window, source, args.color, args.fps, args.paused, args.shots)


class _ArgError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump; the caller returns 2
        raise _ArgError(message)


def _parse_bgr(text: str, option: str = "--background"):
    try:
        vals = [float(t) for t in text.replace(";", ",").split(",")]
    except ValueError:
        raise _ArgError(f"{option} expects B,G,R numbers, got {text!r}") from None
    if len(vals) != 3 or not all(0 <= v <= 255 for v in vals):
        raise _ArgError(f"{option} expects three values 0-255 as B,G,R, got {text!r}")
    return vals


def _parse_numbers(text: str, option: str, count: int):
    try:
        vals = [float(t) for t in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) != count or not all(np.isfinite(vals)):
        raise _ArgError(f"{option} expects {count} comma-separated numbers, got {text!r}")
    return vals


def _warn(prog: str, warnings) -> None:
    for w in warnings:
        print(f"{prog}: warning: {w}", file=sys.stderr)


def _fail(prog: str, message: str) -> int:
    print(f"{prog}: error: {message}", file=sys.stderr)
    return 2


def cli_profile(argv=None) -> int:
    """``taichi-dem profile IMAGE [--roi x0,y0,x1,y1] [--scale M | --width-m W | --scale-points
    u0,v0,u1,v1,D] [--x-range A B] [--background-color B,G,R] [--material-color B,G,R] [--json]
    [--csv F] [--overlay F]``. Prints a short summary (the fitted angle with its standard error;
    a heap's two flanks and their mean), or with ``--json`` one JSON object (keys x, z in metres
    with null where no material, angle_deg, angle_err_deg, heap, warnings, ...) as the last
    stdout line. Doubts go to stderr as ``warning:`` lines (exit 0). Returns 0, or 2 with a
    one-line message on stderr for bad input or an image it cannot read a surface from."""
    prog = "taichi-dem profile"
    p = _Parser(prog=prog, description="Surface profile and slope angle of a bed from a side-view image")
    p.add_argument("image")
    p.add_argument("--roi", default=None, help="analyse only the pixels x0,y0,x1,y1 (x right, y down)")
    p.add_argument("--scale", type=float, default=None, help="metres per pixel (default: image metadata)")
    p.add_argument("--width-m", type=float, default=None,
                   help="the image (or --roi: crop it to the container's inner walls) spans W metres")
    p.add_argument("--scale-points", default=None, help="u0,v0,u1,v1,D: two pixels D metres apart")
    p.add_argument("--x-range", type=float, nargs=2, metavar=("A", "B"), default=None,
                   help="x range in metres for the mean slope angle")
    p.add_argument("--background-color", "--background", dest="background", default=None,
                   help="background colour B,G,R (default: estimated from the top of the image)")
    p.add_argument("--material-color", default=None,
                   help="colour B,G,R of the material: a pixel is material when nearer to it than to the background")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.add_argument("--csv", default=None, help="write the profile as CSV (x_m,z_m,slope)")
    p.add_argument("--overlay", default=None, help="write a PNG with the profile drawn on the image")
    try:
        a = p.parse_args(argv)
        bg = _parse_bgr(a.background, "--background-color") if a.background else None
        mat = _parse_bgr(a.material_color, "--material-color") if a.material_color else None
        pts = _parse_numbers(a.scale_points, "--scale-points", 5) if a.scale_points else None
        roi = None
        if a.roi:
            h, w = read_image(a.image).shape[:2]
            roi = parse_roi(a.roi, w, h)
        res = profile_image(a.image, scale=a.scale, x_range=a.x_range, background=bg, roi=roi,
                            width_m=a.width_m, scale_points=pts, material=mat)
        res["heap"] = heap_flanks(res["x"], res["z"]) if a.x_range is None else None
        if a.csv or a.overlay:
            write_profile_outputs(res, a.csv, a.overlay, res["image"])
    except (_ArgError, ProfileError, OSError, ValueError) as e:
        return _fail(prog, str(e).splitlines()[0] if str(e) else type(e).__name__)
    _warn(prog, res["warnings"])
    z = res["z"]
    n_ok = int(np.isfinite(z).sum())
    heap = res["heap"]
    if a.json:
        out = to_jsonable(res)
        out["heap"] = None if heap is None else {k: heap[k] for k in (
            "left_deg", "right_deg", "angle_deg", "left_err_deg", "right_err_deg", "angle_err_deg", "apex_x",
            "apex_z")}
        print(json.dumps(out, separators=(",", ":")))
        return 0
    print(f"{a.image}: {n_ok}/{len(z)} columns with material, "
          f"{res['metres_per_pixel']:.4g} m/px ({res['scale_source']})")
    print(f"surface z: {np.nanmin(z):.4g} .. {np.nanmax(z):.4g} m, mean {np.nanmean(z):.4g} m")
    if heap is not None:
        print(f"heap: left flank {heap['left_deg']:.2f} +- {heap['left_err_deg']:.2f} deg, right flank "
              f"{heap['right_deg']:.2f} +- {heap['right_err_deg']:.2f} deg, mean {heap['angle_deg']:.2f} "
              f"+- {heap['angle_err_deg']:.2f} deg (apex at x = {heap['apex_x']:.4g} m)")
    rng = "" if res["x_range"] is None else f" over x in [{res['x_range'][0]:.4g}, {res['x_range'][1]:.4g}] m"
    print(f"{'one line through both flanks' if heap else 'mean slope angle'}: {res['angle_deg']:.2f} "
          f"+- {res['angle_err_deg']:.2f} deg{rng} ({res['n_points']} points)")
    if a.csv:
        print(f"profile CSV: {a.csv}")
    if a.overlay:
        print(f"overlay PNG: {a.overlay}")
    return 0


def cli_rod_angle(argv=None) -> int:
    """``taichi-dem rod-angle IMAGE [--aspect L/D] [--expected N] [--roi x0,y0,x1,y1]
    [--background-color B,G,R] [--json]``: mean angle of the rods with the horizontal. ``--json``
    prints one JSON object as the last stdout line (mean_angle_deg, mean_angle_err_deg, count,
    expected, n_flagged, n_split, std_angle_deg, angles_deg, warnings, ...). Doubts (many rods in
    unsplit blobs, a count off the expected one) go to stderr as ``warning:`` lines (exit 0).
    Returns 0, or 2 with a one-line message on stderr for bad input."""
    prog = "taichi-dem rod-angle"
    p = _Parser(prog=prog, description="Mean angle of rods with the horizontal from an image")
    p.add_argument("image")
    p.add_argument("--aspect", type=float, default=None, help="rod L/D, when known")
    p.add_argument("--expected", type=int, default=None, help="number of rods in the picture, when known")
    p.add_argument("--roi", default=None, help="analyse only the pixels x0,y0,x1,y1 (x right, y down)")
    p.add_argument("--background-color", "--background", dest="background", default=None,
                   help="background colour B,G,R (default: estimated from the borders)")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    try:
        a = p.parse_args(argv)
        bg = _parse_bgr(a.background, "--background-color") if a.background else None
        if a.aspect is not None and not a.aspect >= 1:
            raise _ArgError(f"--aspect must be >= 1 (L/D of a spherocylinder), got {a.aspect}")
        if a.expected is not None and a.expected < 1:
            raise _ArgError(f"--expected must be >= 1, got {a.expected}")
        img, meta = read_image(a.image), read_meta(a.image)
        if a.roi:
            img, meta = crop(img, meta, parse_roi(a.roi, img.shape[1], img.shape[0]))
        res = rod_angles_from_image(img, meta=meta, expected_aspect=a.aspect, background=bg, expected=a.expected)
    except (_ArgError, ProfileError, OSError, ValueError) as e:
        return _fail(prog, str(e).splitlines()[0] if str(e) else type(e).__name__)
    res["image"] = a.image
    _warn(prog, res["warnings"])
    if a.json:
        print(json.dumps(res, separators=(",", ":")))
    else:
        exp = "" if a.expected is None else f" of {a.expected} expected"
        print(f"{a.image}: {res['count']} rods{exp} ({res['n_split']} from split blobs), "
              f"{res['n_flagged']} blobs of touching rods left out")
        print(f"mean angle with the horizontal: {res['mean_angle_deg']:.2f} +- {res['mean_angle_err_deg']:.2f} deg "
              f"(std {res['std_angle_deg']:.2f} deg)")
    return 0
