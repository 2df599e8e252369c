"""The bead bed's free surface in the canister's side view, from positions (Ramaioli 2008, §5.5.3,
Fig 5.4-5.6: the thesis read its surface angles from photographs at every 10 % poured). Pure NumPy.

surface_top          -- the highest bead top over each abscissa (the surface a side view shows)
times_at_fractions   -- the first time a growing series (the poured mass) reaches each of some levels
"""
from __future__ import annotations

import numpy as np

__all__ = ["surface_top", "times_at_fractions"]


def surface_top(x, positions, radii, chunk: int = 200):
    """Highest bead top z_i + sqrt(r_i^2 - (x - x_i)^2) over each abscissa x (m) among the beads that
    reach over it (their silhouettes in a side view along y); NaN where none does.

    x: (K,) m; positions: (N, 3) m (x along the view's horizontal, z up); radii: (N,) m."""
    x = np.asarray(x, float).ravel()
    p = np.asarray(positions, float).reshape(-1, 3)
    r = np.asarray(radii, float).ravel()
    out = np.full(x.size, -np.inf)
    for a in range(0, x.size, chunk):
        dx = x[a:a + chunk, None] - p[None, :, 0]
        h2 = r[None, :] ** 2 - dx ** 2
        top = np.where(h2 >= 0.0, p[None, :, 2] + np.sqrt(np.clip(h2, 0.0, None)), -np.inf)
        out[a:a + chunk] = top.max(axis=1, initial=-np.inf)
    return np.where(np.isfinite(out), out, np.nan)


def times_at_fractions(t, value, total: float, fractions):
    """First time (s) at which ``value`` (a series sampled at times ``t``, e.g. the poured mass, kg)
    reaches ``fraction * total`` for each fraction, linear between samples; NaN where it never does."""
    t = np.asarray(t, float).ravel()
    y = np.asarray(value, float).ravel()
    out = []
    for f in np.asarray(fractions, float).ravel():
        level = f * float(total)
        hit = np.flatnonzero(y >= level)
        if hit.size == 0:
            out.append(np.nan)
            continue
        k = int(hit[0])
        if k == 0 or y[k] == y[k - 1]:
            out.append(float(t[k]))
        else:
            out.append(float(t[k - 1] + (level - y[k - 1]) / (y[k] - y[k - 1]) * (t[k] - t[k - 1])))
    return np.asarray(out)
