"""``taichi-dem analyze RUN.h5``: the scene's metrics as a table with units (or, with ``--json``, one
JSON object and nothing else on stdout), plus time-series plots."""
from __future__ import annotations

import json
import os
import sys

import h5py
import numpy as np

from ..io.runfile import open_run, read_series
from .plotting import axis_label, tidy_log_axes, unit_of


def _json_default(o):
    return o.tolist() if isinstance(o, np.ndarray) else str(o)


def _cell(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)) and v and all(isinstance(x, float) for x in v):
        return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"
    return str(v)


def print_table(rows: dict) -> None:
    """``name  value  unit`` lines (the unit from the name, :func:`.plotting.unit_of`)."""
    for k, v in rows.items():
        u = unit_of(k) if isinstance(v, (int, float, list, tuple)) and not isinstance(v, bool) else ""
        print(f"{k:32s} {_cell(v)} {u}".rstrip())


def _read(path: str):
    """(attrs, result, series, n_frames) of a run file; an OSError or FileNotFoundError names the file."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no such run file: {path}")
    from ..io.faults import DamagedRunFile

    try:
        f = open_run(path)
    except DamagedRunFile:
        raise
    except OSError as e:
        raise OSError(str(e) if path in str(e) else f"cannot read {path}: {e}") from None
    with f:
        attrs = {k: (v.decode() if isinstance(v, bytes) else v.item() if isinstance(v, np.generic) else v)
                 for k, v in f.attrs.items()}
        result = json.loads(attrs["result"]) if "result" in attrs else {}
        series = read_series(f)
        n_frames = int(f["frames/time"].shape[0]) if "frames/time" in f else 0
    return attrs, result, series, n_frames


def _window_means(path: str, series: dict, window) -> dict:
    """{name: mean over the window} of every series of a run; ValueError names the run."""
    from taichi_dem.analysis.series import window_mean

    t0, t1 = window
    if len(series.get("time", ())) == 0:
        raise ValueError(f"{path} has no time series")
    t = series["time"]
    step = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    if t[-1] + step < t1:   # a window past the run's last sample would average a shorter span unsaid
        raise ValueError(f"{path} ends at {t[-1]:g} s, before the window's end {t1:g} s")
    try:
        return {k: window_mean(t, v, t0, t1) for k, v in series.items() if k != "time"}
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


def series_figure(t, v, name: str, title: str):
    """One series against time: y labelled with its name and unit (``kinetic energy (J)``)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(t, v)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(axis_label(name))
    ax.set_title(f"{title}: {name}")
    fig.tight_layout()
    return fig


def analyze_run(path: str, json_only: bool = False, plots: bool = True, window=None) -> int:
    """Print a run's metrics: a table with units, or with ``json_only`` one JSON object alone; ``window``
    = (t0, t1) s adds the mean of every series over t0 < t <= t1 as ``<series>_mean`` and ``window``."""
    from ..io.faults import DamagedRunFile
    from ..io.salvage import READ_ERRORS

    try:
        attrs, result, series, n_frames = _read(path)
        means = _window_means(path, series, window) if window else {}
    except FileNotFoundError as e:
        print(f"taichi-dem: error: {e}", file=sys.stderr)
        return 2
    except DamagedRunFile as e:
        return _analyze_damaged(path, e.what.split("; 'taichi-dem repair")[0], json_only, window)
    except ValueError as e:
        print(f"taichi-dem: error: {e}", file=sys.stderr)
        return 2
    except READ_ERRORS as e:
        if not h5py.is_hdf5(path):
            print(f"taichi-dem: error: {e}", file=sys.stderr)
            return 2
        return _analyze_damaged(path, f"a part does not read ({str(e).splitlines()[0]})", json_only, window)
    metrics = {k: v for k, v in result.items() if k not in ("output",)}
    metrics["frames"] = n_frames
    if attrs.get("scene") == "canister" and n_frames:
        from .canister_views import settled_discharge
        metrics.update(settled_discharge(path))
    for k, v in series.items():
        if k != "time" and len(v):
            metrics[f"{k}_final"] = float(v[-1])
    if window:
        metrics["window"] = [float(window[0]), float(window[1])]
        metrics.update({f"{k}_mean": v for k, v in means.items()})
    written = []
    if plots and len(series.get("time", ())) > 1:
        try:
            import matplotlib
            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:
            print("taichi-dem: note: plots need matplotlib: pip install 'taichi-dem[plot]'", file=sys.stderr)
        else:
            base = os.path.splitext(path)[0]
            for k, v in series.items():
                if k == "time" or k.startswith("coil_density_pitch"):   # the canister's: in its Fig 5.13
                    continue
                fig = series_figure(series["time"], v, k, f"{attrs.get('scene', '')} {attrs.get('preset', '')}")
                out = f"{base}_{k}.png"
                fig.savefig(out, dpi=100)
                plt.close(fig)
                written.append(out)
            if attrs.get("scene") == "canister":
                from .canister_figures import figures
                from .canister_views import fig5_9, surface_angles
                written += figures(path)
                rows = surface_angles(path, f"{base}_surface")
                metrics["surface_angles"] = rows
                written += [r["image"] for r in rows]
                written += [p for p in [fig5_9(path, f"{base}_fig5_9.png")] if p]
    metrics["plots"] = written
    if json_only:
        print(json.dumps(metrics, default=_json_default))
        return 0
    print_table({k: v for k, v in metrics.items() if k != "plots"})
    for w in written:
        print(f"wrote {w}")
    return 0


def _analyze_damaged(path: str, what: str, json_only: bool, window) -> int:
    """A damaged run file: the metrics of what reads (frames before the damage; no plots), then one
    line naming the damage; exit 2."""
    from ..io.salvage import survey

    try:
        r = survey(path)
    except OSError as e:
        print(f"taichi-dem: error: {path} is damaged: {what}; nothing reads ({e})", file=sys.stderr)
        return 2
    try:
        import contextlib
        import io

        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            code = analyze_run(r["copy"], json_only=json_only, plots=False, window=window)
    finally:
        os.unlink(r["copy"])
    lost = f"{r['frames']} of {r['frames_listed']} frames" + (f", t = {r['time'][0]:.6g} to {r['time'][1]:.6g} s"
                                                               if r["time"] else "")
    kept = f"the metrics above are of what reads ({lost})" if code == 0 else "nothing of it could be analysed"
    print(f"taichi-dem: error: {path} is damaged: {what}; {kept}; 'taichi-dem repair {path}' keeps it",
          file=sys.stderr)
    return 2


def phase_diagram(paths, out_png: str, json_only: bool = False) -> int:
    """The phase diagram of thesis Fig 3.13 from finished ``rods_periodic`` runs: one point per run at
    (peak E_K / U_R, peak E_K / U_V), coloured by its Vertical Ordering Ratio, labelled by preset."""
    rows = []
    for path in paths:
        try:
            a, res, _, _ = _read(path)
        except OSError as e:
            print(f"taichi-dem: error: {e}", file=sys.stderr)
            return 2
        if a.get("scene") != "rods_periodic" or not res:
            print(f"taichi-dem: error: {path} is not a finished rods_periodic run", file=sys.stderr)
            return 2
        cfg = json.loads(a["config"])
        rows.append(phase_row(path, a.get("preset"), a.get("seed"), cfg, res))
    try:
        draw_phase_diagram(rows, out_png)
    except ImportError as e:
        print(f"taichi-dem: error: {e}", file=sys.stderr)
        return 2
    if json_only:
        print(json.dumps(dict(points=rows, plot=out_png)))
        return 0
    for r in rows:
        print(f"{r['label']:24s} L {r['L'] * 1e3:5.1f} mm  Gamma {r['gamma']:4.1f}  E/U_R {r['ek_over_ur']:8.3g}  "
              f"E/U_V {r['ek_over_uv']:8.3g}  angle {r['bottom_layers_mean_angle']:5.1f} deg  VOR {r['vor']:.2f}  "
              f"{r['regime']}")
    print(f"wrote {out_png}")
    return 0


def phase_row(run: str, preset, seed, cfg: dict, res: dict) -> dict:
    """One point of the phase diagram: a rods_periodic run's configuration ``cfg`` and result ``res``
    (its ``--json`` observables: peak_fluctuant_energy, vor, bottom_layers_mean_angle, sim_time)."""
    return dict(run=run, label=_phase_label(dict(preset=preset), res, cfg), D=cfg["diameter"], L=cfg["length"],
                rho=cfg["density"], gamma=cfg["peak_acceleration"], seed=seed, peak_ek=res["peak_fluctuant_energy"],
                vor=res["vor"], bottom_layers_mean_angle=res["bottom_layers_mean_angle"])


def draw_phase_diagram(rows: list, out_png: str) -> list:
    """Fig 3.13 of :func:`phase_row` points into ``out_png``; adds ``ek_over_ur``, ``ek_over_uv`` and
    ``regime`` to each row (recomputed from D, L, rho and the peak energy, not copied from the run) and
    returns the rows. Seeds of one configuration get the seed in their label. ImportError without
    matplotlib."""
    from taichi_dem.analysis.energy import phase_diagram_points

    labels = [r["label"] for r in rows]
    for r in rows:   # seeds of one configuration: the seed tells their points apart
        if labels.count(r["label"]) > 1:
            r["label"] += f", seed {r['seed']}"
    pts = phase_diagram_points([r["peak_ek"] for r in rows], np.array([r["D"] for r in rows]),
                               np.array([r["L"] for r in rows]), np.array([r["rho"] for r in rows]),
                               vor=[r["vor"] for r in rows], labels=[r["label"] for r in rows])
    fig = phase_figure(pts)
    fig.savefig(out_png, dpi=110)
    for r, x, y, reg in zip(rows, pts["x"], pts["y"], pts["regime"]):
        r["ek_over_ur"], r["ek_over_uv"], r["regime"] = float(x), float(y), str(reg)
    return rows


def doses(paths, out_png: str, json_only: bool = False) -> int:
    """Fig 5.11: the doses of several canister runs against NPM in one plot; their doses as JSON."""
    from .canister_figures import doses_figure, read_doses

    rows = []
    try:
        for path in paths:
            a, _, _, _ = _read(path)
            if a.get("scene") != "canister":
                raise ValueError(f"{path} is a {a.get('scene')} run, not a canister run")
            d = read_doses(path)
            rows.append(dict(run=path, label=d["label"], dose_mass=d["doses"].tolist(), dose_npm=d["npm"].tolist()))
        doses_figure(paths, out_png)
    except (OSError, ValueError, KeyError) as e:
        print(f"taichi-dem: error: {e}", file=sys.stderr)
        return 2
    except ImportError:
        print("taichi-dem: error: --doses needs matplotlib: pip install 'taichi-dem[plot]'", file=sys.stderr)
        return 2
    if json_only:
        print(json.dumps(dict(runs=rows, plot=out_png)))
        return 0
    for r in rows:
        print(f"{r['label']:12s} {len(r['dose_mass'])} doses, g: " + " ".join(f"{1e3 * m:.2f}" for m in r["dose_mass"]))
    print(f"wrote {out_png}")
    return 0


def ensemble_stats(paths, window) -> dict:
    """Repeated runs of one configuration (different seeds): each run's mean of every series over the
    window t0 < t <= t1 and, per series, the ensemble mean, sample standard deviation and standard error
    (``analysis.series.ensemble_summary``). Returns dict(scene, seeds, runs=[dict(run, seed, means)],
    names, stats={series: summary}); ValueError (one line) for an unreadable run, a run too short for the
    window, or runs of different scenes or configurations."""
    from taichi_dem.analysis.series import ensemble_summary

    runs = []
    try:
        for path in paths:
            attrs, _, series, _ = _read(path)
            runs.append(dict(run=path, scene=attrs.get("scene"), config=json.loads(attrs.get("config", "{}")),
                             seed=attrs.get("seed"), means=_window_means(path, series, window)))
    except OSError as e:
        raise ValueError(str(e)) from None
    first = runs[0]
    for r in runs[1:]:
        if r["scene"] != first["scene"]:
            raise ValueError(f"{r['run']} is a {r['scene']} run, {first['run']} a {first['scene']} run")
        diff = sorted(k for k in set(first["config"]) | set(r["config"])
                      if first["config"].get(k) != r["config"].get(k))
        if diff:
            raise ValueError(f"{r['run']} and {first['run']} differ in {', '.join(diff)}: an ensemble "
                             "is made of runs of one configuration (only the seed differs)")
    names = [k for k in first["means"] if all(k in r["means"] for r in runs)]
    return dict(scene=first["scene"], seeds=[r["seed"] for r in runs], runs=runs, names=names,
                stats={k: ensemble_summary([r["means"][k] for r in runs]) for k in names})


def ensemble(paths, window, json_only: bool = False) -> int:
    """``analyze RUN... --window T0 T1``: :func:`ensemble_stats` printed (a table, or one JSON object)."""
    try:
        e = ensemble_stats(paths, window)
    except ValueError as err:
        print(f"taichi-dem: error: {err}", file=sys.stderr)
        return 2
    runs, names, stats, seeds = e["runs"], e["names"], e["stats"], e["seeds"]
    if len(set(map(str, seeds))) < len(seeds):
        print(f"taichi-dem: note: seeds repeat ({seeds}): the same seed gives the same run", file=sys.stderr)
    if not json_only:
        print(f"{e['scene']}: {len(runs)} runs, seeds {seeds}, means over {window[0]:g} < t <= {window[1]:g} s")
        for k in names:
            s = stats[k]
            per_run = " ".join(f"{r['means'][k]:.4g}" for r in runs)
            print(f"{k:28s} {s['mean']:.4g} +- {s['std']:.2g} (sem {s['sem']:.2g}) {unit_of(k)}   runs: {per_run}")
        return 0
    print(json.dumps(dict(scene=e["scene"], window=[float(window[0]), float(window[1])], seeds=seeds,
                          runs=[dict(run=r["run"], seed=r["seed"], **{f"{k}_mean": r["means"][k] for k in names})
                                for r in runs],
                          ensemble=stats), default=_json_default))
    return 0


def _phase_label(attrs: dict, res: dict, cfg: dict) -> str:
    """A point's label: the preset (or "L 16 mm" for a custom rod), the peak acceleration and the
    simulated time ("quick, 3 g, 0.25 s"; it read "quick 0s")."""
    name = attrs.get("preset") or f"L {cfg['length'] * 1e3:.3g} mm"
    t = res["sim_time"]
    when = f"{t:.3g} s" if t < 100 else f"{t:.0f} s"
    return f"{name}, {cfg['peak_acceleration']:.3g} g, {when}"


def phase_figure(pts):
    """The Fig 3.13 figure of :func:`analysis.energy.phase_diagram_points` ``pts``: log axes holding the
    regime boundaries at 1, round tick labels only; returns the matplotlib Figure."""
    import matplotlib
    matplotlib.use("Agg")
    from taichi_dem.analysis.energy import plot_phase_diagram

    ax = plot_phase_diagram(pts, path=None)
    ax.set_title("rods_periodic: phase diagram (thesis Fig 3.13)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    for lim, v in ((ax.set_xlim, pts["x"]), (ax.set_ylim, pts["y"])):   # the boundaries at 1 in view
        v = np.asarray(v, float)[np.isfinite(v) & (np.asarray(v, float) > 0)]
        lo, hi = (min(0.5, 0.5 * v.min()), max(2.0, 4.0 * v.max())) if len(v) else (0.1, 10.0)
        lim(lo, hi)
    tidy_log_axes(ax)
    ax.figure.tight_layout()
    return ax.figure
