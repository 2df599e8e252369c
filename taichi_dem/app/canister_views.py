"""The canister's side views from a run file (``taichi-dem analyze`` of a ``canister`` run).

- The free-surface angle near the outlet at every 10 % poured (thesis §5.5.3, Fig 5.4-5.6: "the
  surface reaches about 24 degrees before avalanching and settles near 16"). Read twice: from a
  side view rendered from the frame nearest each level, the walls and the coil drawn, by
  :func:`analysis.profile.profile_image` (the way the thesis read its photographs), and from the
  beads' own silhouette (:func:`analysis.canister_surface.surface_top`), over the throat's front half.
- Fig 5.9: the discharge coloured by layers of equal mass of the fill as it lay settled at the first
  dose's start (not as generated, in the air above the throat), and the rank correlation of a bead's
  removal time with its settled height (§5.5.4: "it is not a FIFO silo").
"""
from __future__ import annotations

import json
import math
import os

import h5py
import numpy as np

from taichi_dem.analysis.canister_surface import surface_top, times_at_fractions
from taichi_dem.analysis.discharge import fifo_rank_correlation, height_layers
from taichi_dem.analysis.profile import ProfileError, profile_image
from taichi_dem.io.runfile import read_series

FRACTIONS = tuple(round(0.1 * k, 1) for k in range(1, 10))
FIG5_9_PANELS = 6


def _read(path: str) -> dict:
    with h5py.File(path, "r") as f:
        cfg = json.loads(f.attrs["config"])
        return dict(config=cfg, frame_time=f["frames/time"][()], mass=f["particles/mass"][()],
                    left=f["particles/left_time"][()],
                    series=read_series(f, ("time", "poured_mass")))


def front_range(cfg: dict) -> tuple:
    """The throat's front half along x (m): where the thesis measures the surface angle near the outlet."""
    return 0.5 * cfg["throat_length"], cfg["throat_length"]


def surface_angles(path: str, out_dir: str, fractions=FRACTIONS, x_range=None, width: int = 1280,
                   height: int = 720) -> list:
    """One dict per poured fraction reached: ``poured_fraction``, ``time`` (s, when the poured mass
    reached it), ``frame_time`` (s, of the frame used: the nearest), ``poured_fraction_at_frame``,
    ``angle_image_deg`` and ``angle_image_err_deg`` (profile of the rendered view, positive rising
    toward the outlet), ``angle_positions_deg`` (the beads' silhouette), ``image`` (the PNG, in
    ``out_dir``). Levels the run did not reach are left out."""
    from taichi_dem.render.frames import read_run_frame, render_run

    d = _read(path)
    cfg, ser = d["config"], d["series"]
    if "poured_mass" not in ser or len(ser["time"]) < 2 or len(d["frame_time"]) == 0:
        return []
    total = float(d["mass"].sum())
    lo, hi = x_range if x_range is not None else front_range(cfg)
    grid = np.linspace(lo, hi, 241)
    os.makedirs(out_dir, exist_ok=True)
    rows = []
    for f, tf in zip(fractions, times_at_fractions(ser["time"], ser["poured_mass"], total, fractions)):
        if not np.isfinite(tf):
            continue
        k = int(np.argmin(np.abs(d["frame_time"] - tf)))
        fr = read_run_frame(path, k)
        alive = fr["alive"]
        top = surface_top(grid, fr["position"][alive], fr["radius"][alive])
        ok = np.isfinite(top)
        row = dict(poured_fraction=f, time=float(tf), frame_time=fr["time"],
                   poured_fraction_at_frame=float(np.interp(fr["time"], ser["time"], ser["poured_mass"]) / total),
                   angle_positions_deg=(math.degrees(math.atan(np.polyfit(grid[ok], top[ok], 1)[0]))
                                        if ok.sum() >= 2 else None))
        png = os.path.join(out_dir, f"poured_{100 * f:02g}pc.png")
        render_run(path, k, "side", "species", png, width, height)
        try:
            prof = profile_image(png, x_range=(lo, hi))
            row.update(angle_image_deg=prof["angle_deg"], angle_image_err_deg=prof["angle_err_deg"])
        except ProfileError as e:
            row.update(angle_image_deg=None, angle_image_err_deg=None, image_note=str(e))
        row["image"] = png
        rows.append(row)
    return rows


def _settled(path: str, n_layers: int | None = None):
    """(run data of :func:`_read`, frame index, that frame, tags) of the frame at the first dose's start,
    or None: what :func:`settled_layers`, :func:`settled_discharge` and :func:`fig5_9` share."""
    from taichi_dem.render.frames import read_run_frame

    d = _read(path)
    cfg = d["config"]
    before = np.flatnonzero(d["frame_time"] <= cfg["settle_time"] + 1e-9)
    if before.size == 0:
        return None
    k = int(before[-1])
    fr = read_run_frame(path, k)
    alive = fr["alive"]
    tags = np.full(len(alive), -1, np.int32)
    n = int(n_layers or cfg.get("n_layers", 6))
    tags[alive] = height_layers(fr["position"][alive, 2], d["mass"][alive], n)
    return d, k, fr, tags


def settled_layers(path: str, n_layers: int | None = None):
    """(frame index, tags (N,), settled height z (N,) m) of the frame at the first dose's start (the
    last at or before ``settle_time``): layers 0..n_layers-1 of equal mass, bottom up, among the beads
    inside then (-1 for the others); None when the file has no such frame."""
    got = _settled(path, n_layers)
    if got is None:
        return None
    _, k, fr, tags = got
    return k, tags, fr["position"][:, 2].copy()


def settled_discharge(path: str) -> dict:
    """``discharge_rank_correlation_settled_height``: Spearman's rho of removal time against the height
    in the settled fill (+1: first in, first out; beads never removed rank last), and that frame's time."""
    got = _settled(path)
    if got is None:
        return {}
    d, k, fr, tags = got
    inside = tags >= 0
    if np.isfinite(d["left"][inside]).sum() < 2:
        return {}
    rho = fifo_rank_correlation(fr["position"][inside, 2], d["left"][inside])["rho"]
    return dict(discharge_rank_correlation_settled_height=float(rho), settled_frame_time=float(d["frame_time"][k]))


def fig5_9(path: str, out_png: str, panels: int = FIG5_9_PANELS, width: int = 960, height: int = 400) -> str | None:
    """Side views from the settled fill to the run's last frame, the beads coloured by settled layer
    (thesis Fig 5.9), in one picture framed on the settled fill; returns its path (None without a
    settled frame)."""
    from taichi_dem.render.colors import colors_for
    from taichi_dem.render.frames import material_bounds, read_run_frame
    from taichi_dem.render.renderer import render_frame

    got = _settled(path)
    if got is None:
        return None
    d, k0, settled, tags = got
    times = d["frame_time"]
    picks = np.unique(np.searchsorted(times, np.linspace(times[k0], times[-1], panels)).clip(k0, len(times) - 1))
    colors = colors_for("tag", tag=np.maximum(tags, 0))
    bounds = material_bounds(settled)                         # every panel framed on the settled fill
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    cols = 3
    rows = int(math.ceil(len(picks) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.6 * rows), squeeze=False)
    total = float(d["mass"].sum())
    for ax, k in zip(axes.ravel(), picks):
        fr = read_run_frame(path, int(k))
        img, _ = render_frame(fr["position"], None, fr["radius"], None, colors, view="side", width=width,
                              height=height, bounds=bounds, container=fr["container"], alive=fr["alive"])
        ax.imshow(img[:, :, ::-1])
        gone = float(d["mass"][~fr["alive"]].sum()) / total
        ax.set_title(f"t = {fr['time']:.2f} s, poured {gone:.0%}", fontsize=9)
    for ax in axes.ravel():
        ax.axis("off")
    fig.suptitle("canister: beads coloured by their layer in the settled fill (thesis Fig 5.9)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png
