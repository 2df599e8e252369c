"""Measure isolated contacts in a running Simulation: first touch, last release and the normal
velocities before and after, for any number of contacts running side by side in one model.

Each contact is described by a gap function of the state (m, > 0 apart) and a relative normal
velocity function (m/s, > 0 separating). Gaps are sampled every step and their zero crossings
interpolated linearly between steps; velocities are the leapfrog's ``velocity_half`` (exact in
free flight, without gravity)."""
import numpy as np


def track(sim, gaps, normal_speeds, steps: int, each_step=None):
    """Step ``sim`` one step at a time for ``steps`` steps. ``gaps(s)`` and ``normal_speeds(s)``
    return arrays (one entry per contact) from ``sim.read()``. Returns a dict of arrays:
    v_in, v_out (normal speeds before the first touch and after the last release), t_touch,
    t_release (s), duration (s), touches (number of separate touches), restitution = -v_out/v_in.
    ``each_step(sim)``: called after every step (e.g. to force a neighbour rebuild)."""
    s = sim.read()
    g0 = np.asarray(gaps(s), float)
    v_in = np.asarray(normal_speeds(s), float)
    n = len(g0)
    t_touch = np.full(n, np.nan)
    t_release = np.full(n, np.nan)
    touches = np.zeros(n, int)
    prev, t_prev = g0, sim.time
    for _ in range(steps):
        sim.step(1)
        if each_step is not None:
            each_step(sim)
        s = sim.read()
        g = np.asarray(gaps(s), float)
        on = (prev > 0) & (g <= 0)
        off = (prev <= 0) & (g > 0)
        frac = prev / np.where(prev != g, prev - g, 1.0)
        tc = t_prev + (sim.time - t_prev) * frac
        t_touch = np.where(on & np.isnan(t_touch), tc, t_touch)
        touches += on
        t_release = np.where(off, tc, t_release)
        prev, t_prev = g, sim.time
    v_out = np.asarray(normal_speeds(sim.read()), float)
    assert np.all(prev > 0), "a contact had not ended by the last step"
    return dict(v_in=v_in, v_out=v_out, t_touch=t_touch, t_release=t_release, duration=t_release - t_touch,
                touches=touches, restitution=-v_out / v_in)
