"""The canister's figures of thesis ch. 5 from run files (``taichi-dem analyze`` of a ``canister`` run).

Numbers come from :mod:`analysis.dosing` on the run file's particles (mass, species, ``left_time``) and
series; this module only reads and draws (matplotlib, the ``plot`` extra):

- Fig 5.10: dose mass against the normalised poured mass (eq 5.2), per species underneath, and the
  mass in the coil's last 3.36 pitches before each dose (dotted);
- Fig 5.11: several runs' doses against NPM (``analyze a.h5 b.h5 --doses PNG``);
- Fig 5.13: bead volume density along the coil, a value per pitch, at half the turning time of
  several doses;
- Fig 5.14: mass poured in each of the eight intervals of a dose cycle, an early and a late dose.
"""
from __future__ import annotations

import json
import os

import h5py
import numpy as np

from taichi_dem.analysis.dosing import cycle_interval_masses, cycle_windows, dose_masses, dose_masses_by_species, npm
from taichi_dem.io.runfile import read_series

N_INTERVALS = 8


def read_doses(path: str) -> dict:
    """Doses and their context from a canister run file: dict(config, doses (n,) kg, by_species (n, S),
    npm (n,), starts (n,) s, window (n,) kg before each dose, interval (n, 8) kg, species_radius (S,) m: the
    mean bead radius of each species, series, label)."""
    with h5py.File(path, "r") as f:
        a = dict(f.attrs)
        cfg = json.loads(a["config"])
        left = f["particles/left_time"][()]
        mass = f["particles/mass"][()]
        species = f["particles/species"][()]
        radius = f["particles/radius"][()]
        series = read_series(f)
    t = series["time"]
    cycle = cfg["dose_time"] + cfg["rest_time"]
    result = json.loads(a["result"]) if "result" in a else {}
    # a run still going, or resumed and killed: its last sample (a result can be an earlier segment's)
    t_end = max(float(result.get("sim_time", 0.0)), float(t[-1]) if len(t) else 0.0)
    n = int(np.floor((t_end - cfg["settle_time"]) / cycle + 1e-9))
    n = max(n, 0)
    starts, ends = cycle_windows(n, cfg["dose_time"], cfg["rest_time"], t_start=cfg["settle_time"])
    atol = 0.5 * float(a.get("dt", 1e-6))
    doses = dose_masses(left, mass, starts, ends, atol=atol)
    n_species = int(species.max()) + 1
    species_radius = np.array([radius[species == k].mean() if np.any(species == k) else np.nan
                               for k in range(n_species)])
    preset = a.get("preset", "")
    preset = preset.decode() if isinstance(preset, bytes) else preset
    return dict(config=cfg, doses=doses,
                by_species=dose_masses_by_species(left, mass, species, n_species, starts, ends, atol=atol),
                species_radius=species_radius,
                npm=npm(doses, float(mass.sum())), starts=starts,
                window=np.interp(starts, t, series["coil_window_mass"]) if n else np.zeros(0),
                interval=cycle_interval_masses(left, mass, starts, cycle, N_INTERVALS, atol=atol),
                series=series, label=preset or os.path.basename(path))


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _finish(plt, fig, ax, path: str, xlabel: str, ylabel: str, title: str, legend_size: int = 7) -> str:
    """Label, lay out, write and close one figure; returns its path."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=legend_size)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figures(path: str) -> list:
    """Write Fig 5.10, 5.13 and 5.14 of one run next to it (RUN_fig5_10.png, ...); returns the paths."""
    d = read_doses(path)
    if len(d["doses"]) == 0:
        return []
    plt = _plt()
    base = os.path.splitext(path)[0]
    out = []
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.plot(d["npm"], 1e3 * d["doses"], "o-", label="dose")
    for s in range(d["by_species"].shape[1]):
        ax.plot(d["npm"], 1e3 * d["by_species"][:, s], "--", lw=0.8,
                label=f"species {s} (radius {1e3 * d['species_radius'][s]:.3g} mm)")
    ax.plot(d["npm"], 1e3 * d["window"], ":", color="k", label="in the coil's last 3.36 pitches before the dose")
    out.append(_finish(plt, fig, ax, f"{base}_fig5_10.png", "normalised poured mass NPM (eq 5.2)", "mass (g)",
                       f"canister {d['label']}: doses (thesis Fig 5.10)"))
    cfg, ser = d["config"], d["series"]
    keys = sorted((k for k in ser if k.startswith("coil_density_pitch")), key=lambda k: int(k[18:]))
    if keys:
        fig, ax = plt.subplots(figsize=(6.5, 4))
        x = (np.arange(len(keys)) + 1) * cfg["pitch"]
        pick = np.unique(np.linspace(0, len(d["starts"]) - 1, min(5, len(d["starts"]))).astype(int))
        for k in pick:
            tk = d["starts"][k] + 0.5 * cfg["dose_time"]
            i = int(np.argmin(np.abs(ser["time"] - tk)))
            ax.plot(x, [ser[key][i] for key in keys], "o-", label=f"dose {k + 1}, NPM {d['npm'][k]:.2f}")
        out.append(_finish(plt, fig, ax, f"{base}_fig5_13.png", "coil length x (m): one value per pitch, upstream of x",
                           "bead volume density (volume free of wire)",
                           f"canister {d['label']}: density along the coil (thesis Fig 5.13)"))
    fig, ax = plt.subplots(figsize=(6.5, 4))
    edges = np.arange(N_INTERVALS + 1) * (cfg["dose_time"] + cfg["rest_time"]) / N_INTERVALS
    mid = 0.5 * (edges[1:] + edges[:-1])
    for k in sorted({0, len(d["doses"]) - 1}):
        ax.plot(mid, 1e3 * d["interval"][k], "o-", label=f"dose {k + 1}")
    ax.axvline(cfg["dose_time"], color="grey", lw=0.8)
    out.append(_finish(plt, fig, ax, f"{base}_fig5_14.png", "time in the dose cycle (s); the coil rests right of the line",
                       "mass poured per interval (g)", f"canister {d['label']}: within a dose (thesis Fig 5.14)"))
    return out


def doses_figure(paths, out_png: str) -> str:
    """Fig 5.11: the doses of several canister runs against NPM, one curve each."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for p in paths:
        d = read_doses(p)
        ax.plot(d["npm"], 1e3 * d["doses"], "o-", label=d["label"])
    return _finish(plt, fig, ax, out_png, "normalised poured mass NPM (eq 5.2)", "dose mass (g)",
                   "canister: doses of several runs (thesis Fig 5.11)", legend_size=8)
