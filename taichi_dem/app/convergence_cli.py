"""``taichi-dem convergence SCENE``: the command, its table and its work-precision figure, over the
report of :func:`.convergence.run_convergence`."""
from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from ..engine.params import ParameterError
from .convergence import DEFAULT_NS, run_convergence

def format_table(report: dict) -> str:
    rows = report["rows"]
    obs = list(report["reference"]["values"])
    head = f"{'n':>5} {'prec':>4} {'wall_s':>9} {'p-steps/s':>10} " + " ".join(f"{o[:22]:>22}" for o in obs)
    lines = [f"convergence of {report['scene']} (preset {report['preset']}): relative error against the "
             f"n={report['reference']['n']} f64 reference", report["note"], head]
    for r in rows:
        if r["failed"]:
            lines.append(f"{r['n']:>5} {r['precision']:>4}  failed: {r['failed']}")
            continue
        cells = []
        for o in obs:
            e = r["errors"].get(o)
            c = "-" if e is None else f"{e:.2e}"
            if "stderr" in r and r["stderr"].get(o) is not None:
                c += f"+-{r['stderr'][o]:.1e}"
            cells.append(f"{c:>22}")
        lines.append(f"{r['n']:>5} {r['precision']:>4} {r['wall_time']:>9.3g} {r['particle_steps_per_s']:>10.3g} "
                     + " ".join(cells))
    lines.append("reference values: " + ", ".join(f"{k}={v:.6g}" for k, v in report["reference"]["values"].items()))
    return "\n".join(lines)


def plot(report: dict, path: str) -> str:
    """Log-log PNG of relative error against wall time, one panel per observable, a line per precision."""
    import matplotlib.pyplot as plt

    fig = figure(report)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure(report: dict):
    """The Figure of :func:`plot`."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise RuntimeError("the convergence plot needs matplotlib: pip install 'taichi-dem[plot]' "
                           f"(or pip install matplotlib); {e}") from None
    from .plotting import tidy_log_axes

    obs = list(report["reference"]["values"])
    fig, axes = plt.subplots(1, len(obs), figsize=(4.2 * len(obs), 3.8), squeeze=False)
    for ax, o in zip(axes[0], obs):
        for prec, mk in (("f64", "o-"), ("f32", "s--")):
            pts = [(r["wall_time"], r["errors"][o], r["n"], (r.get("stderr") or {}).get(o)) for r in report["rows"]
                   if r["precision"] == prec and not r["failed"] and r["errors"].get(o) and r["wall_time"]]
            if not pts:
                continue
            x, y = [p[0] for p in pts], [p[1] for p in pts]
            ax.plot(x, y, mk, label=prec)
            if any(p[3] for p in pts):
                ax.errorbar(x, y, yerr=[p[3] or 0 for p in pts], fmt="none", capsize=2, alpha=0.6)
            for p in pts:
                ax.annotate(f"n={p[2]}", (p[0], p[1]), textcoords="offset points", xytext=(3, 3), fontsize=7)
        ax.set_xscale("log")
        ax.set_yscale("log")
        tidy_log_axes(ax)
        ax.set_xlabel("wall time of the stepping (s)")
        ax.set_ylabel("relative error")
        ax.set_title(o, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{report['scene']} ({report['preset']}): error vs run time, reference n={report['reference']['n']} "
                 "f64", fontsize=10)
    fig.tight_layout()
    return fig


def _json_clean(x):
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _json_clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_clean(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return _json_clean(x.item())
    return x


def cli_convergence(argv=None) -> int:
    """``taichi-dem convergence SCENE [--json] [--out PNG] [--quick|--full] [--ns 5,10,..] ...``"""
    p = argparse.ArgumentParser(prog="taichi-dem convergence",
                                description="error of a scene's observables against run time, dt = t_c/n, "
                                            "f32 and f64, against the finest f64 run")
    p.add_argument("scene")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.add_argument("--out", default=None, help="PNG of error against wall time (log-log)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quick", dest="quick", action="store_true", default=True,
                   help="the scene's reduced preset (default; bed: 384 spheres)")
    g.add_argument("--full", dest="quick", action="store_false", help="the scene's full preset (bed: peers)")
    p.add_argument("--preset", default=None, help="explicit preset (overrides --quick/--full)")
    p.add_argument("--ns", default=",".join(map(str, DEFAULT_NS)), help="steps per contact duration, comma separated")
    p.add_argument("--precisions", default="f32,f64")
    p.add_argument("--seeds", default=None, help="ensemble seeds, comma separated (default: the scene's)")
    p.add_argument("--arch", default="cpu", choices=("cpu", "cuda", "vulkan"))
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    try:
        a = p.parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    try:
        ns = [int(x) for x in a.ns.split(",") if x.strip()]
        seeds = None if a.seeds is None else [int(x) for x in a.seeds.split(",") if x.strip()]
        rep = run_convergence(a.scene, ns=ns, precisions=[x.strip() for x in a.precisions.split(",") if x.strip()],
                              seeds=seeds, quick=a.quick, preset=a.preset, arch=a.arch, threads=a.threads,
                              progress=not a.quiet)
        if a.out:
            rep["plot"] = plot(rep, a.out)
    except (ParameterError, ValueError) as e:
        sys.stderr.write(f"taichi-dem convergence: error: {e}\n")
        return 2
    except RuntimeError as e:
        sys.stderr.write(f"taichi-dem convergence: error: {e}\n")
        return 3
    if a.json:
        print(json.dumps(_json_clean(rep)))
    else:
        print(format_table(rep))
        if a.out:
            print(f"plot: {a.out}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(cli_convergence())
