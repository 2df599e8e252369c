"""``taichi-dem analyze RUN.h5``: the scene's metrics as a table and JSON, plus time-series plots."""
from __future__ import annotations

import json
import os
import sys


from .io import open_run
import numpy as np


def analyze_run(path: str, json_only: bool = False, plots: bool = True) -> int:
    if not os.path.isfile(path):
        print(f"taichi-dem: error: no such run file: {path}", file=sys.stderr)
        return 2
    try:
        f = open_run(path)
    except OSError as e:
        print(f"taichi-dem: error: cannot read {path}: {e}", file=sys.stderr)
        return 2
    with f:
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        result = json.loads(attrs["result"]) if "result" in attrs else {}
        series = {k: f["series"][k][()] for k in f["series"]} if "series" in f else {}
        n_frames = int(f["frames/time"].shape[0]) if "frames/time" in f else 0
    metrics = {k: v for k, v in result.items() if k not in ("output",)}
    metrics["frames"] = n_frames
    for k, v in series.items():
        if k != "time" and len(v):
            metrics[f"{k}_final"] = float(v[-1])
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
                if k == "time":
                    continue
                fig, ax = plt.subplots(figsize=(6, 3.5))
                ax.plot(series["time"], v)
                ax.set_xlabel("time (s)")
                ax.set_ylabel(k)
                ax.set_title(f"{attrs.get('scene', '')} {attrs.get('preset', '')}: {k}")
                fig.tight_layout()
                out = f"{base}_{k}.png"
                fig.savefig(out, dpi=100)
                plt.close(fig)
                written.append(out)
    metrics["plots"] = written
    if not json_only:
        for k, v in metrics.items():
            if k != "plots":
                print(f"{k:32s} {v}")
        for w in written:
            print(f"wrote {w}")
    print(json.dumps(metrics, default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o)))
    return 0


def phase_diagram(paths, out_png: str, json_only: bool = False) -> int:
    """The phase diagram of thesis Fig 3.13 from finished ``rods_periodic`` runs: one point per run at
    (peak E_K / U_R, peak E_K / U_V), coloured by its Vertical Ordering Ratio, labelled by preset."""
    from analysis.energy import phase_diagram_points, plot_phase_diagram

    rows = []
    for path in paths:
        if not os.path.isfile(path):
            print(f"taichi-dem: error: no such run file: {path}", file=sys.stderr)
            return 2
        with open_run(path) as f:
            a = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        if a.get("scene") != "rods_periodic" or "result" not in a:
            print(f"taichi-dem: error: {path} is not a finished rods_periodic run", file=sys.stderr)
            return 2
        cfg, res = json.loads(a["config"]), json.loads(a["result"])
        rows.append(dict(run=path, label=f"{a.get('preset') or ''} {res['sim_time']:.0f}s".strip(),
                         D=cfg["diameter"], L=cfg["length"], rho=cfg["density"], gamma=cfg["peak_acceleration"],
                         peak_ek=res["peak_fluctuant_energy"], vor=res["vor"],
                         bottom_layers_mean_angle=res["bottom_layers_mean_angle"]))
    pts = phase_diagram_points([r["peak_ek"] for r in rows], np.array([r["D"] for r in rows]),
                               np.array([r["L"] for r in rows]), np.array([r["rho"] for r in rows]),
                               vor=[r["vor"] for r in rows], labels=[r["label"] for r in rows])
    try:
        import matplotlib
        matplotlib.use("Agg")
        ax = plot_phase_diagram(pts, path=None)
    except ImportError as e:
        print(f"taichi-dem: error: {e}", file=sys.stderr)
        return 2
    ax.set_title("rods_periodic: phase diagram (thesis Fig 3.13)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    for lim, v in ((ax.set_xlim, pts["x"]), (ax.set_ylim, pts["y"])):   # the boundaries at 1 in view
        v = np.asarray(v, float)[np.isfinite(v) & (np.asarray(v, float) > 0)]
        lo, hi = (min(0.5, 0.5 * v.min()), max(2.0, 4.0 * v.max())) if len(v) else (0.1, 10.0)
        lim(lo, hi)
    ax.figure.tight_layout()
    ax.figure.savefig(out_png, dpi=110)
    for r, x, y, reg in zip(rows, pts["x"], pts["y"], pts["regime"]):
        # recomputed from the configuration (D, L, rho) and the peak energy, not copied from the run
        r["ek_over_ur"], r["ek_over_uv"], r["regime"] = float(x), float(y), str(reg)
    if not json_only:
        for r in rows:
            print(f"{r['label']:20s} L {r['L'] * 1e3:5.1f} mm  Gamma {r['gamma']:4.1f}  E/U_R {r['ek_over_ur']:8.3g}  "
                  f"E/U_V {r['ek_over_uv']:8.3g}  angle {r['bottom_layers_mean_angle']:5.1f} deg  VOR {r['vor']:.2f}  "
                  f"{r['regime']}")
        print(f"wrote {out_png}")
    print(json.dumps(dict(points=rows, plot=out_png)))
    return 0
