"""The tables of a sweep (:mod:`.sweep`): ``results.csv`` (one row per case), ``summary.csv`` (the ensemble
over seeds of each configuration) and, for ``rods_periodic``, the phase diagram of Fig 3.13.

CSV only, no Parquet: a sweep's table has tens to hundreds of rows, which CSV holds exactly (floats
written as Python's shortest round-trip repr, so a value read back is the run's bit for bit) and every
tool reads (``pandas.read_csv``, a spreadsheet); Parquet would add pandas and pyarrow (about 100 MB)
to the sweep's install for no gain at that size.
"""
from __future__ import annotations

import csv
import json
import math
import os

from .sweep_plan import TIMING

# result keys that are not observables of the case (they are columns already, or say where and how it ran)
NOT_OBSERVABLES = ("scene", "preset", "seed", "output", "arch", "precision", "resumed_from", "renders",
                   "interrupted", "signal") + TIMING
# observables left out of the summary: bookkeeping, the same for every seed by construction
NOT_SUMMARISED = ("n_particles", "steps", "sim_time", "mass_in", "mass_inside", "mass_out")


def cell(v) -> str:
    """A CSV cell: floats as their shortest exact repr (read back bit for bit), lists and dicts as JSON."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(float(v))     # float: a NumPy float's repr is np.float64(...)
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return str(v)


def param_columns(cases: list[dict]) -> list[str]:
    """preset, seed, then every grid and --set key (in the order first given)."""
    keys = []
    for c in cases:
        for k in c["params"]:
            if k not in keys:
                keys.append(k)
    return ["preset", "seed"] + keys


def results_table(cases: list[dict], rows: dict) -> tuple[list[str], list[dict]]:
    """(columns, one dict per case in case order): case, scene, the parameters, status, message, the
    run's JSON observables (named as there; one named like a parameter gets ``result_``), wall time,
    particle-steps/s, the run file (relative to the sweep's folder)."""
    params = param_columns(cases)
    obs = []
    out = []
    for c in cases:
        r = rows[c["name"]]
        line = dict(case=c["name"], scene=c["scene"], preset=c["preset"] or "", seed=c["seed"])
        line.update({k: c["params"].get(k) for k in params[2:]})
        line.update(status=r["status"], message=r["message"])
        for k, v in r["result"].items():
            if k in NOT_OBSERVABLES:
                continue
            name = f"result_{k}" if k in params or k in ("case", "status", "message", "run_file") else k
            if name not in obs:
                obs.append(name)
            line[name] = v
        for k in TIMING:
            line[k] = r["result"].get(k)
        line["run_file"] = os.path.basename(c["path"])
        out.append(line)
    return ["case", "scene"] + params + ["status", "message"] + obs + list(TIMING) + ["run_file"], out


def write_csv(path: str, columns: list[str], rows: list[dict]) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            w.writerow([cell(r.get(k)) for k in columns])
    os.replace(tmp, path)


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def summary_table(cases: list[dict], table: list[dict], window=None) -> tuple[list[str], list[dict]]:
    """The ensemble over seeds of each configuration (every parameter but the seed): per numeric
    observable of the results, n, mean, std (ddof 1), sem, min, max of its ok runs
    (``analysis.series.ensemble_summary``, as ``analyze --window``); with ``window`` = (t0, t1) also
    each series' time mean over t0 < t <= t1 (``analyze.ensemble_stats``), as ``SERIES_mean``."""
    from taichi_dem.analysis.series import ensemble_summary

    from .analyze import ensemble_stats

    keys = [k for k in param_columns(cases) if k != "seed"]
    groups = {}
    for c, line in zip(cases, table):
        groups.setdefault(tuple(cell(line.get(k)) for k in keys), []).append((c, line))
    out = []
    stats_cols = ("n", "mean", "std", "sem", "min", "max")
    for members in groups.values():
        ok = [(c, line) for c, line in members if line["status"] == "ok"]
        base = {k: members[0][1].get(k) for k in keys}
        base["seeds"] = " ".join(str(line["seed"]) for _, line in ok)
        if not ok:
            continue
        names = [k for k, v in ok[0][1].items() if k not in keys and k not in ("case", "scene", "seed", "status",
                 "message", "run_file") + TIMING + NOT_SUMMARISED and _number(v)]
        for k in names:
            vals = [line.get(k) for _, line in ok]
            if all(_number(v) for v in vals):
                out.append(dict(base, observable=k, window="", **ensemble_summary(vals)))
        if window is not None:
            e = ensemble_stats([c["path"] for c, _ in ok], window)
            for k in e["names"]:
                out.append(dict(base, observable=f"{k}_mean", window=f"{window[0]:g} {window[1]:g}", **e["stats"][k]))
    return keys + ["seeds", "observable", "window", *stats_cols], out


def phase_diagram(cases: list[dict], table: list[dict], out_png: str) -> int:
    """Fig 3.13 from the ok rows of a rods_periodic sweep (those with a finite peak fluctuant energy):
    returns the number of points drawn (0: none, nothing written)."""
    from .analyze import draw_phase_diagram, phase_row

    rows = []
    for c, line in zip(cases, table):
        pk = line.get("peak_fluctuant_energy")
        if line["status"] == "ok" and _number(pk) and math.isfinite(pk) and _number(line.get("vor")):
            rows.append(phase_row(c["path"], c["preset"], c["seed"], c["config"], line))
    if rows:
        draw_phase_diagram(rows, out_png)
    return len(rows)
