"""Has a poured bed landed? Spheres released at rest at t = 0 that have touched nothing since move at
exactly v_z = -g t (free fall); any contact (floor, wall, neighbour) takes them off that line. Pure NumPy."""
from __future__ import annotations

import numpy as np


def free_fall_fraction(velocity_z, time: float, g: float = 9.81, rel: float = 0.05) -> float:
    """Fraction of the particles whose vertical velocity (m/s) is within ``rel`` of the free-fall value
    -g t at ``time`` (s) after a release at rest: those that have not touched anything yet. 0 for t <= 0
    (nothing can be told apart from rest). ``rel`` 5 %: a single contact of the linear law changes v_z
    by a fraction e of the impact speed, far more."""
    vz = np.asarray(velocity_z, dtype=float).ravel()
    if time <= 0 or len(vz) == 0:
        return 0.0
    v_ff = -g * time
    return float(np.mean(np.abs(vz - v_ff) <= rel * abs(v_ff)))


def landing_time(top: float, g: float = 9.81) -> float:
    """Free-fall time (s) from height ``top`` (m) to the floor at z = 0, sqrt(2 top / g): an upper bound on
    when the last sphere of a pour from rest lands."""
    return float(np.sqrt(2.0 * max(top, 0.0) / g))
