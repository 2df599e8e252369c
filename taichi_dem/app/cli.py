"""``taichi-dem`` command line (also ``python -m taichi_dem``).

Errors in the user's input print one line ``taichi-dem: error: ...`` and exit with code 2;
a simulation that goes wrong (non-finite values, runaway overlap) exits with code 3; a run whose
disk fills up (no room for the run file) exits with code 4 (docs/faults.md).
"""
from __future__ import annotations

import json
import math
import os
import sys

from ..engine.params import ParameterError, describe, parse_set
from ..engine.errors import WorkersStalled
from .registry import as_registry
from .cli_parser import DELEGATED, _delegate, build_parser  # noqa: F401 (build_parser: tests, docs)
from .file_commands import cmd_export, cmd_repair


EXIT_NO_ROOM = 4    # the run file's disk is full (or a quota, or a file-size limit): docs/faults.md


def _err(msg: str, code: int = 2) -> int:
    print(f"taichi-dem: error: {msg}", file=sys.stderr)
    return code


def _no_room_line(out: str, r: dict) -> str:
    """The one line of a run stopped because its run file found no room (result ``r`` of run_scene)."""
    k, t, c = r["frames_kept"], r["last_frame_time"], r["checkpoint_time"]
    after = f"after frame {k} at t = {t:.6g} s" if k else "before the first frame"
    ckpt = f"the checkpoint at t = {c:.6g} s" if c is not None else "no checkpoint"
    left = "" if r.get("closed", True) else " (left marked open for writing: --resume repairs it)"
    return (f"{r['no_room']} {after}; {k} frames and {ckpt} are in {out}{left}; {r['no_room_advice']} and "
            f"`taichi-dem run --resume {out}`")


def _exit_now(code: int) -> None:
    """End the process at once where a run file could not be closed (HDF5 would crash at exit)."""
    from ..io.room import abandoned

    if abandoned():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def _check_backend(args) -> None:
    """--arch and --threads checked before anything is built or Taichi starts: threads below 1 and a
    backend this machine lacks are refused (ParameterError); threads above the cores are capped, with a note."""
    from ..engine import runtime

    if getattr(args, "arch", None) is not None:
        runtime.check_arch(args.arch)
    args.threads, note = runtime.check_threads(args.threads)
    if note:
        print(f"taichi-dem: note: {note}", file=sys.stderr)


def cmd_list(args, scenes) -> int:
    for name in scenes.names():
        sc = scenes.get(name)
        print(f"{name:20s} {sc.summary}  [presets: {', '.join(sc.presets)}]")
    return 0


def show_run_config(args) -> int:
    from ..io import open_run
    from .runconfig import dump_config, run_config_of

    if not args.config:
        raise ParameterError(f"show {args.scene}: a run file; add --config to print the TOML that reruns it")
    from ..io.salvage import READ_ERRORS

    try:
        with open_run(args.scene) as f:
            attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    except READ_ERRORS as e:
        raise ParameterError(f"{args.scene}: cannot open as a run file ({str(e).splitlines()[0]})") from None
    if "scene" not in attrs:
        raise ParameterError(f"{args.scene}: not a taichi-dem run file (no scene attribute)")
    cfg = run_config_of(attrs)
    if args.json:
        print(json.dumps(cfg))
    else:
        print(dump_config(cfg, f"{args.scene}: rerun with  taichi-dem run --config THIS.toml --out NEW.h5"), end="")
    return 0


def cmd_show(args, scenes) -> int:
    if os.path.isfile(args.scene) or args.scene.endswith((".h5", ".hdf5")):
        return show_run_config(args)
    if args.config:
        raise ParameterError("--config prints the definition of a run: give a run file (show RUN.h5 --config)")
    sc = scenes.get(args.scene)
    rows = describe(sc.params)
    if args.json:
        print(json.dumps(dict(scene=sc.name, summary=sc.summary, thesis=sc.thesis, parameters=rows,
                              presets=sc.presets, memory=_memory_line(sc))))
        return 0
    print(f"{sc.name}: {sc.summary} (thesis {sc.thesis})")
    print(f"{'parameter':22s} {'default':>12s} {'unit':8s} {'allowed':18s} description")
    for r in rows:
        d = r["default"]
        d = f"{d:g}" if isinstance(d, float) else str(d)
        print(f"{r['name']:22s} {d:>12s} {r['unit']:8s} {r['range']:18s} {r['doc']}")
    print("presets:")
    for k, v in sc.presets.items():
        print(f"  {k}: {json.dumps(v) if v else '(defaults)'}")
    print(f"memory: {_memory_line(sc)}")
    return 0


def _memory_line(sc) -> str:
    """The run's memory estimate for the defaults against what this machine has (engine.footprint),
    from the scene's count(); a scene without one is estimated by `run`, from its built model
    (building it can take minutes: the canister's fill)."""
    from ..engine import footprint

    if getattr(sc, "count", None) is None:
        return "estimated by 'run' from the built model, before anything is compiled (no particle count here)"
    est = footprint.estimate(int(sc.count(sc.resolve(None, {}))))
    host = footprint.host_available()
    have = f"; this machine has {footprint.size(host)} available" if host is not None else ""
    return f"a run with the defaults needs {footprint.describe(est)}{have}"


def fresh_default_out(scene: str, preset: str | None, overwrite: bool = False) -> str:
    """The run file when no --out is given: runs/SCENE[-PRESET].h5, or with that taken (a finished or a
    broken run) the first free runs/SCENE[-PRESET]-K.h5, K = 2, 3, ... (named in a note on stderr);
    with --overwrite the first name, replaced."""
    base = os.path.join("runs", f"{scene}{'-' + preset if preset else ''}")
    path, k = base + ".h5", 1
    while not overwrite and (os.path.exists(path) or os.path.exists(path + ".part")):
        k += 1
        path = f"{base}-{k}.h5"
    if k > 1:
        print(f"taichi-dem: note: {base}.h5 exists; writing {path} (--out names the file)", file=sys.stderr)
    return path


def cmd_run(args, scenes) -> int:
    from .runner import RunComplete, run_scene

    if args.config is not None:
        from .runconfig import apply_config, load_config

        if args.resume is not None:
            raise ParameterError("--resume takes the run's definition from the run file; give no --config")
        apply_config(args, load_config(args.config), vars(build_parser().parse_args(["run"])))
    overrides = parse_set(args.set)
    _check_backend(args)
    if args.resume is None and args.scene is None:
        raise ParameterError("run: give a SCENE, or --resume RUN.h5")
    if args.resume is not None:
        if args.scene is not None or overrides or args.preset is not None:
            raise ParameterError("--resume takes the scene, preset and --set values from the run file; "
                                 "give none of them")
        if not os.path.exists(args.resume):
            raise ParameterError(f"--resume {args.resume}: no such file")
    out = args.resume or args.out
    if out is None:
        out = fresh_default_out(args.scene, args.preset, args.overwrite)
    for name in ("duration", "frames_every", "checkpoint_every", "render_every"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ParameterError(f"--{name.replace('_', '-')} {v!r} must be a positive number of seconds")
    if args.image and os.path.exists(args.image) and not args.overwrite:
        raise ParameterError(f"{args.image} exists; pass --overwrite to replace it")
    from ..io.faults import NoRoom

    try:
        result = run_scene(args.scene, args.preset, overrides, duration=args.duration, out=out,
                           frames_every=args.frames_every, arch=args.arch, precision=args.precision,
                           seed=args.seed, progress=not args.quiet and not args.json, overwrite=args.overwrite,
                           threads=args.threads, resume=args.resume, checkpoint_every=args.checkpoint_every,
                           render_every=args.render_every, render_color=args.color, registry=scenes)
    except RunComplete as e:
        print(f"taichi-dem: {e}", file=sys.stderr)
        if args.json:
            print(json.dumps(e.result, default=float))
        return 0
    except NoRoom as e:          # before the first frame: nothing kept
        code = _err(f"{e.reason} writing {out} before the first frame: nothing kept; {e.advice} and run again",
                    EXIT_NO_ROOM)
        _exit_now(code)
        return code
    if result.get("no_room"):
        if args.json:
            print(json.dumps(result, default=float))
        code = _err(_no_room_line(out, result), EXIT_NO_ROOM)
        _exit_now(code)
        return code
    if result.get("interrupted"):
        if args.json:
            print(json.dumps(result, default=float))
        return _err(f"interrupted by {result['interrupted']} at t = {result['sim_time']:.6g} s; final frame and "
                    f"checkpoint written to {out}; continue with: taichi-dem run --resume {out}",
                    128 + int(result["signal"]))
    if args.image:
        from ..render import render_run

        from .picture_args import picture_kwargs

        render_run(out, -1, "side", args.color, args.image, **picture_kwargs(args))
        result["image"] = args.image
    if args.json:
        print(json.dumps(result, default=float))
    else:
        skip = {"scene", "preset", "output", "arch", "precision", "seed"}
        print(f"{result['scene']} ({result['preset'] or 'defaults'}): {result['n_particles']} particles, "
              f"{result['steps']} steps, {result['sim_time']:.4g} s simulated in {result['wall_time']:.3g} s "
              f"({result['particle_steps_per_s']:.3g} particle-steps/s) -> {out}")
        for k, v in result.items():
            if k not in skip and k not in ("n_particles", "steps", "sim_time", "wall_time", "particle_steps_per_s"):
                print(f"  {k:28s} {v}")
    return 0


def _bench_sized(args, scenes) -> int:
    from .bench_sized import check_layers, check_n, describe, run_bench_sized

    if args.n is not None and args.scene is not None:
        raise ParameterError("bench: --n and --scene exclude each other")
    if args.steps_per_launch is not None or args.rod_feature:
        raise ParameterError("bench: --steps-per-launch and --rod-feature go with the peers' bed (plain bench)")
    steps = 1000 if args.steps is None else args.steps
    if steps < 1 or args.warmup < 0:
        raise ParameterError(f"bench: --steps must be >= 1 and --warmup >= 0, got {steps} and {args.warmup}")
    if args.n is not None:
        try:
            check_n(args.n)
            check_layers(args.n, args.layers)
        except ValueError as e:
            raise ParameterError(f"bench: {e}") from None
    else:
        sc = scenes.get(args.scene)                 # unknown names: ParameterError with the known ones
        sc.resolve(args.preset or ("quick" if "quick" in sc.presets else None), parse_set(args.set))
    if args.set and args.scene is None:
        raise ParameterError("bench: --set goes with --scene S")
    if args.layers is not None and args.n is None:
        raise ParameterError("bench: --layers goes with --n N")
    r = run_bench_sized(n=args.n, scene_name=args.scene, preset=args.preset, overrides=parse_set(args.set),
                        steps=steps, warmup=args.warmup,
                        arch=args.arch, precision=args.precision, threads=args.threads, progress=not args.json,
                        registry=scenes, profile=args.profile, layers=args.layers)
    print(json.dumps(r) if args.json else describe(r))
    return 0


def cmd_bench(args, scenes) -> int:
    from .bench import run_bench

    _check_backend(args)
    if args.n is not None or args.scene is not None:
        return _bench_sized(args, scenes)
    if args.profile or args.set:
        raise ParameterError(f"bench: {'--profile' if args.profile else '--set'} goes with --n N or --scene S")
    if args.layers is not None:
        raise ParameterError("bench: --layers goes with --n N")
    if args.preset is not None or args.steps is not None:
        raise ParameterError("bench: --preset and --steps go with --n N or --scene S (plain bench is the peers' bed)")
    r = run_bench(settle=args.settle, shake=args.shake, arch=args.arch, precision=args.precision,
                  threads=args.threads, steps_per_launch=args.steps_per_launch, rod_feature=args.rod_feature,
                  progress=not args.json, registry=scenes)
    if args.json:
        print(json.dumps(r))
    else:
        print(f"bed: {r['n_particles']} spheres, {r['steps']} steps ({r['settle']} settle + {r['shake']} shake), "
              f"{r['wall_time']:.2f} s stepping + {r['compile_time']:.2f} s compile -> "
              f"{r['particle_steps_per_s']:.3g} particle-steps/s ({r['arch']}, {r['precision']})")
        for k, v in r.items():
            if k.startswith("kinetic") or k.startswith("bed_top"):
                print(f"  {k:28s} {v:.4g}")
    return 0


def cmd_ibbm(args, scenes=None) -> int:
    from taichi_dem.analysis.ibbm import ibbm_summary

    if not (math.isfinite(args.gamma) and args.gamma >= 0):
        raise ParameterError(f"--gamma {args.gamma!r} must be a finite peak acceleration >= 0 (in g)")
    r = ibbm_summary(args.gamma)
    if args.json:
        print(json.dumps(r, default=float))
    else:
        for k, v in r.items():
            print(f"{k:26s} {v}")
    return 0


def cmd_analyze(args, scenes=None) -> int:
    from .analyze import analyze_run, doses, ensemble, phase_diagram

    if args.window is not None and not args.window[1] > args.window[0]:
        return _err(f"--window {args.window[0]:g} {args.window[1]:g}: T1 must exceed T0 (s)")
    if args.doses:
        if args.window is not None or args.phase_diagram:
            return _err("--doses draws the doses of canister runs: it takes neither --window nor --phase-diagram")
        return doses(args.run, args.doses, json_only=args.json)
    if args.phase_diagram:
        if args.window is not None:
            return _err("--window and --phase-diagram do not combine: the diagram uses each run's final VOR "
                        "and last-cycle energy peak")
        return phase_diagram(args.run, args.phase_diagram, json_only=args.json)
    if len(args.run) > 1:
        if args.window is None:
            return _err("several run files: give --window T0 T1 for their ensemble (or --phase-diagram PNG)")
        return ensemble(args.run, args.window, json_only=args.json)
    return analyze_run(args.run[0], json_only=args.json, plots=not args.no_plots, window=args.window)


def _one_line_warnings():
    """A run file marked open for writing is reported in one line, ``taichi-dem: note: ...``."""
    import warnings

    from ..io import OpenForWriteWarning

    shown = warnings.showwarning
    if getattr(shown, "one_line", False):
        return

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, OpenForWriteWarning):
            print(f"taichi-dem: note: {message}", file=sys.stderr)
        else:
            shown(message, category, filename, lineno, file, line)
    show.one_line = True
    warnings.showwarning = show


def cmd_sweep(args, scenes) -> int:
    from .sweep import cmd_sweep as sweep

    return sweep(args, scenes)


def main(argv=None, registry=None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit code. ``registry``: the
    scenes to offer (a mapping name -> scene, default the installed ones, :mod:`.registry`)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    _one_line_warnings()
    if argv and argv[0] in DELEGATED:
        mod, func, _ = DELEGATED[argv[0]]
        return _delegate(mod, func)(argv[1:])
    p = build_parser()
    try:
        args = p.parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    if args.command is None:
        p.print_help()
        return 0
    handler = {"list": cmd_list, "show": cmd_show, "run": cmd_run, "bench": cmd_bench, "ibbm": cmd_ibbm,
               "analyze": cmd_analyze, "export": cmd_export,
               "repair": cmd_repair, "sweep": cmd_sweep}[args.command]
    try:
        scenes = None
        if args.command in ("list", "show", "run", "bench", "sweep"):
            scenes = as_registry(registry)
        return handler(args, scenes)
    except ParameterError as e:
        return _err(str(e))
    except FileExistsError as e:
        return _err(str(e))
    except FloatingPointError as e:
        return _err(f"simulation stopped: {e}", 3)
    except WorkersStalled as e:
        return _err(f"simulation stopped: {e}", 3)
    except KeyboardInterrupt:
        return _err("interrupted", 130)
    except BrokenPipeError:    # stdout piped into a reader that quit (`| head`): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())   # so the interpreter's final flush does not raise again
        return 1
