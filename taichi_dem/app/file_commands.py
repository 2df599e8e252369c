"""``taichi-dem export`` and ``taichi-dem repair``: the commands that turn a run file into files for other
tools (XDMF for ParaView, VTK XML frames) and mend one a killed run left (docs/checkpoints.md). Bad input
raises :class:`ParameterError`, which :func:`taichi_dem.app.cli.main` prints in one line, exit 2."""
from __future__ import annotations

import json
import os

from ..engine.params import ParameterError


def _require_hdf5(path: str) -> None:
    """An existing HDF5 file, or ParameterError in one line."""
    import h5py

    if not os.path.isfile(path):
        raise ParameterError(f"{path}: no such run file")
    if not h5py.is_hdf5(path):
        raise ParameterError(f"{path}: not an HDF5 file")


def cmd_export(args, scenes=None) -> int:
    from ..io import open_run
    from ..io.xdmf import write_xdmf

    if not args.xdmf and not args.vtk:
        raise ParameterError("export: say what to write (--xdmf, --vtk DIR)")
    if args.every < 1:
        raise ParameterError(f"export: --every {args.every}: must be 1 or more")
    if args.vtk and os.path.exists(args.vtk) and not os.path.isdir(args.vtk):
        raise ParameterError(f"export: --vtk {args.vtk}: exists and is not a folder")
    _require_hdf5(args.run)
    try:
        f = open_run(args.run)
    except OSError as e:
        raise ParameterError(f"{args.run}: cannot open as a run file ({e})") from None
    from ..io.salvage import READ_ERRORS

    with f:
        if "frames" not in f or "particles" not in f:
            raise ParameterError(f"{args.run}: not a taichi-dem run file (no /frames, /particles)")
        outline = None
        try:
            if "walls" not in f:           # a file from before /walls: the renderer's outline of the container
                from ..render.framing import container_segments

                c = f.attrs.get("container")
                outline = container_segments(json.loads(c) if c else None)
            done = {}
            if args.xdmf:
                done["xdmf"], done["frames"] = write_xdmf(f, args.run, args.out, outline=outline)
            if args.vtk:
                from ..io.vtu import export_vtk

                stem = os.path.splitext(os.path.basename(args.run))[0]
                done["pvd"], done["vtk_frames"] = export_vtk(f, args.vtk, stem, every=args.every)
        except READ_ERRORS as e:
            raise ParameterError(f"{args.run} is damaged: a part does not read ({str(e).splitlines()[0]}); "
                                 f"'taichi-dem repair {args.run}' keeps what reads") from None
    if args.json:
        print(json.dumps(dict(done, run=args.run)))
    else:
        if "xdmf" in done:
            print(f"wrote {done['xdmf']}: {done['frames']} frames of {args.run} (open it in ParaView with the XDMF "
                  "Reader)")
        if "pvd" in done:
            print(f"wrote {done['pvd']} and {done['vtk_frames']} .vtu files beside it (every {args.every}. frame of "
                  f"{args.run})")
    return 0


def cmd_repair(args, scenes=None) -> int:
    import h5py

    from ..io import repair
    from ..io.xdmf import write_xdmf

    from ..io.faults import BusyRunFile, check_not_busy

    _require_hdf5(args.run)
    try:
        check_not_busy(args.run, "repair")
    except BusyRunFile as e:
        raise ParameterError(str(e)) from None
    try:
        r = repair(args.run)
        with h5py.File(args.run, "r") as f:
            if "frames" not in f or "particles" not in f:
                raise ParameterError(f"{args.run}: not a taichi-dem run file (no /frames, /particles)")
            r["xdmf"] = write_xdmf(f, args.run)[0]
    except OSError as e:
        raise ParameterError(f"{args.run}: cannot repair ({str(e).splitlines()[0]})") from None
    r["run"] = args.run
    if r["damaged"]:
        if args.json:
            print(json.dumps(r))
        ck = r["checkpoint"]
        span = f" (t = {r['time'][0]:.6g} to {r['time'][1]:.6g} s)" if r["time"] else ""
        ckpt = f"the checkpoint at t = {ck['time']:.6g} s" if ck else "no checkpoint (none survived)"
        raise ParameterError(f"{args.run} is damaged: {r['damaged']}; kept what reads: {r['frames']} frames{span} "
                             f"and {ckpt}, now in {args.run}; the damaged original is {r['original']}")
    if args.json:
        print(json.dumps(r))
        return 0
    kept = f"kept {r['frames']} frames"
    if r["time"]:
        kept += f" (t = {r['time'][0]:.6g} to {r['time'][1]:.6g} s)"
    if r["dropped_frames"]:
        kept += f", dropped {r['dropped_frames']} unfinished"
    ck = r["checkpoint"]
    series = f"{r['series_rows']} series rows"
    if r["dropped_series_rows"]:
        series += f" (dropped {r['dropped_series_rows']} unfinished)"
    mark = "cleared the open-for-write mark" if r["cleared"] else "was not marked open for writing"
    ckpt = f"t = {ck['time']:.6g} s" if ck else "none"
    print(f"{args.run}: {mark}; {kept}; {series}; newest checkpoint {ckpt}; wrote {r['xdmf']}")
    return 0
