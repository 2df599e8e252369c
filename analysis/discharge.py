"""Order of discharge of the canister (Ramaioli 2008, §5.5.4: "it is not a FIFO silo"). Pure NumPy.

residence_times             -- removal time minus insertion time
spearman_rho                -- Spearman rank correlation, average ranks for ties
fifo_rank_correlation       -- rank correlation of initial position vs removal time ("not FIFO")
height_layers               -- layers of equal mass by height (the coloured layers of Fig 5.9)
"""
from __future__ import annotations

import numpy as np

__all__ = ["residence_times", "spearman_rho", "fifo_rank_correlation", "height_layers"]


def residence_times(left_time, insert_time=0.0):
    """Time each bead spent in the canister: left_time - insert_time (s); NaN while inside.

    insert_time: scalar or (N,) s (the end of filling, or each bead's creation time).
    """
    return np.asarray(left_time, dtype=float).ravel() - np.asarray(insert_time, dtype=float)

def _ranks(x):
    """Ranks 1..n with ties given their average rank (+inf allowed, ranked last)."""
    order = np.argsort(x, kind="stable")
    xs = x[order]
    new = np.concatenate([[True], xs[1:] != xs[:-1]])
    grp = np.cumsum(new) - 1
    first = np.flatnonzero(new)
    last = np.concatenate([first[1:], [x.size]]) - 1
    avg = (first + last) / 2.0 + 1.0
    r = np.empty(x.size)
    r[order] = avg[grp]
    return r

def spearman_rho(x, y):
    """Spearman rank correlation (Pearson correlation of average ranks); float in [-1, 1].

    x, y: (n,) float, n >= 2, no NaN (+-inf allowed). NaN when either is constant.
    """
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if x.size != y.size or x.size < 2:
        raise ValueError("need two arrays of the same length >= 2")
    if np.isnan(x).any() or np.isnan(y).any():
        raise ValueError("NaN in input")
    rx, ry = _ranks(x) - (x.size + 1) / 2.0, _ranks(y) - (y.size + 1) / 2.0
    den = np.sqrt((rx ** 2).sum() * (ry ** 2).sum())
    return float((rx * ry).sum() / den) if den > 0 else float("nan")

def fifo_rank_correlation(initial_position, left_time, unremoved="last"):
    """Spearman rank correlation between a bead's initial position and its removal time (§5.5.4).

    §5.5.4: "it is evident that this configuration does not pour first what is fed first into the
    canister (i.e. it is not a FIFO silo)". With initial_position = the initial height above the
    canister floor (the filling order: beads fed first lie lowest), a FIFO (mass-flow) canister
    gives rho -> +1, a LIFO one (top first) rho -> -1; |rho| well below 1 means neither.
    initial_position can also be the initial coordinate along the canister length, front to back.

    Parameters
    ----------
    initial_position : (N,) m.  left_time : (N,) s, NaN for beads still inside.
    unremoved : "last" (beads still inside rank after every removed bead, tied among themselves:
        they leave later, time unknown) or "exclude" (drop them).

    Returns dict: ``rho`` (float), ``n`` (beads used), ``n_removed``.
    """
    x = np.asarray(initial_position, dtype=float).ravel()
    t = np.asarray(left_time, dtype=float).ravel()
    if x.size != t.size:
        raise ValueError("initial_position and left_time must have the same length")
    gone = np.isfinite(t)
    if unremoved == "last":
        xx, tt = x, np.where(gone, t, np.inf)
    elif unremoved == "exclude":
        xx, tt = x[gone], t[gone]
    else:
        raise ValueError("unremoved must be 'last' or 'exclude'")
    return dict(rho=spearman_rho(xx, tt), n=int(xx.size), n_removed=int(gone.sum()))


def height_layers(z, mass, n_layers: int) -> np.ndarray:
    """Layer index 0..n_layers-1 (bottom to top) of equal total mass, from heights z (m) and masses (kg):
    a bead's layer is the share of the mass at or below it, in n_layers steps. int32 (N,)."""
    order = np.argsort(z)
    cum = np.cumsum(np.asarray(mass, float)[order])
    layer = np.minimum((cum - 1e-15) / cum[-1] * n_layers, n_layers - 1).astype(int)
    tags = np.zeros(len(z), np.int32)
    tags[order] = layer
    return tags
