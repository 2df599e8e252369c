"""Helix walls: the gap of a shaft end to the wire of a helical dosing coil (thesis §5.5.1).

The coil is a wire of radius WR whose centre line is the helix

    c(s) = origin + CR (cos th(s) u + sin th(s) v) + s w,   th(s) = handed 2 pi s / P + phi,   s in [0, L],

of coil radius CR, pitch P and axial length L about the axis through ``origin`` along the unit vector
``w``; (u, v, w) is a right-handed orthonormal frame (:func:`helix_frame_np`), ``handed`` = +1 for a
right-handed coil, -1 for a left-handed one, and ``phi`` (rad) the coil's rotation about its axis (a
turning auger: phi = omega t, and its surface moves at omega w x (point - origin)). The wire's ends
are closed by hemispherical caps: the closest point of the centre line clamps s to [0, L]. All lengths
are in m, angles in rad.

The thesis' algorithm (§5.5.1, fig 5.8) first bounds the distance from below by the distance to the
cylinder the helix lies on, and only then unfolds the helix (cylindrical coordinates) to find the
closest point. Unfolding gives a first guess, not the closest point: near the axis (beta < 1 below)
the guess can be up to half a pitch off, and near the wire's ends the nearest unfolded turn may lie
beyond them while another turn holds the closest point. Here, in the
particle's cylindrical coordinates (rho, psi, a) and in turns t = s / P, the squared distance is

    f(t) = rho^2 + CR^2 - 2 rho CR cos(2 pi (t - t_j)) + P^2 (t - a / P)^2,   t_j = j + handed (psi - phi) / (2 pi),

t_j being the unfolded guesses (the centre line passes the particle's angle psi at t = t_j). f'' > 0
wherever cos(2 pi (t - t_j)) > -1 / beta, beta = 4 pi^2 rho CR / P^2: every interior local minimum
lies in one such convex arc |t - t_j| < h = arccos(-1 / beta) / (2 pi) (h = 1/2 when beta <= 1, f then
convex everywhere), at most one per turn, and f' is increasing there. The exact global minimum over
[0, L] is thus the least of: each turn's arc minimum (a safeguarded Newton iteration on f' = 0 in the
arc clipped to [0, L], bisection whenever Newton leaves the bracket or f'' <= 0) and the two ends.

:func:`helix_gap` is the ``ti.func`` for the contact kernels; :func:`helix_closest_np` the same
mathematics in NumPy over every turn (the reference of the tests), with :func:`helix_frame_np`,
:func:`helix_points_np` (outlines) and :func:`helix_length_of_wire_np`.
"""

import math

import numpy as np
import taichi as ti

# gap returned when the particle is out of reach (m): far beyond any reach, finite in f32
HELIX_FAR = 1e30
# safeguarded Newton: at most this many steps per turn (f64, the tests' points: worst turn <= 13, mostly <= 6)
NEWTON_MAX = 40
# stop when a step is below this many turns (f64 ~1e-14 m of s; f32 cannot do better than ~1e-7 turn)
NEWTON_TOL = {"f32": 2e-7, "f64": 1e-12}

_TWO_PI = 2.0 * math.pi
_FOUR_PI2 = 4.0 * math.pi * math.pi


def _newton_tol():
    """Step tolerance (turns) for the runtime's default float, read when the kernel is compiled."""
    return NEWTON_TOL["f64"] if ti.lang.impl.current_cfg().default_fp == ti.f64 else NEWTON_TOL["f32"]


# ------------------------------------------------------------------------------------------------ numpy

def helix_frame_np(axis):
    """Right-handed orthonormal frame (u, v, w), arrays of shape (3,), with w = axis / |axis|.

    u is the projection, normalised, of x (or of y when the axis is within ~25 deg of x) on the plane
    normal to w, and v = w x u: the z axis gets (x, y, z), the x axis (y, z, x). Raises ValueError on a
    zero or non-finite axis.
    """
    w = np.asarray(axis, dtype=float).reshape(3)
    n = float(np.linalg.norm(w))
    if not (n > 0 and math.isfinite(n)):
        raise ValueError(f"helix axis {axis!r} must be a non-zero finite vector")
    w = w / n
    e = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = e - (e @ w) * w
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    return u, v, w


def _check(coil_radius, pitch, length, handed):
    if not (coil_radius > 0 and pitch > 0 and length >= 0):
        raise ValueError(f"helix needs coil_radius > 0, pitch > 0, length >= 0 (m), got "
                         f"{coil_radius!r}, {pitch!r}, {length!r}")
    if handed not in (1, -1):
        raise ValueError(f"helix handed must be +1 or -1, got {handed!r}")


def helix_length_of_wire_np(coil_radius, pitch, length):
    """Length (m) of the centre line: L sqrt(1 + (2 pi CR / P)^2)."""
    return length * math.sqrt(1.0 + (_TWO_PI * coil_radius / pitch) ** 2)


def helix_points_np(origin, u, v, w, coil_radius, pitch, length, phase, handed, n):
    """n points of the centre line (array (n, 3), m) at s = 0, L/(n-1), ..., L (outlines, tests)."""
    _check(coil_radius, pitch, length, handed)
    s = np.linspace(0.0, length, int(n))
    th = handed * _TWO_PI * s / pitch + phase
    o, u, v, w = (np.asarray(x, dtype=float).reshape(3) for x in (origin, u, v, w))
    return (o + coil_radius * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * v) + s[:, None] * w)


def helix_candidates_np(p, origin, u, v, w, coil_radius, pitch, length, phase, handed,
                        max_iter=100, tol=1e-14):
    """Every candidate of the exact minimisation for one point p (m, shape (3,)).

    Returns (s, dist): arrays of the parameters s (m) of each turn's arc minimum (clipped to [0, L])
    and of the two ends, and their distances (m) to p. The global minimum is at ``argmin(dist)``; the
    others tell how clear it is (tests skip the normal of near-ties: two turns equally close).
    """
    _check(coil_radius, pitch, length, handed)
    p, o, u, v, w = (np.asarray(x, dtype=float).reshape(3) for x in (p, origin, u, v, w))
    d = p - o
    a, x, y = d @ w, d @ u, d @ v
    rho = math.hypot(x, y)
    psi = math.atan2(y, x)
    at, lt = a / pitch, length / pitch
    c0 = handed * (psi - phase) / _TWO_PI
    c0 -= math.floor(c0)
    beta = _FOUR_PI2 * rho * coil_radius / pitch ** 2
    h = 0.5 if beta <= 1.0 else math.acos(-1.0 / beta) / _TWO_PI
    gamma = rho * coil_radius / pitch ** 2
    j = np.arange(math.ceil(-h - c0), math.floor(lt + h - c0) + 1, dtype=float)
    lo = np.maximum(-h, -c0 - j)
    hi = np.minimum(h, lt - c0 - j)
    keep = lo <= hi
    j, lo, hi = j[keep], lo[keep], hi[keep]
    bt = at - c0 - j

    def df(t):  # f' / (2 P^2)
        return _TWO_PI * gamma * np.sin(_TWO_PI * t) + t - bt

    def d2f(t):  # f'' / (2 P^2)
        return _FOUR_PI2 * gamma * np.cos(_TWO_PI * t) + 1.0

    glo, ghi = df(lo), df(hi)
    at_lo, at_hi = glo >= 0, ghi <= 0
    t = np.clip(0.0, lo, hi)
    blo, bhi = lo.copy(), hi.copy()
    live = ~(at_lo | at_hi)
    for _ in range(max_iter):
        if not live.any():
            break
        g, gp = df(t), d2f(t)
        blo = np.where(live & (g < 0), t, blo)
        bhi = np.where(live & (g >= 0), t, bhi)
        with np.errstate(divide="ignore", invalid="ignore"):
            tn = t - g / gp
        ok = (gp > 0) & (tn >= blo) & (tn <= bhi)       # inclusive: a converged step is 0
        tn = np.where(ok, tn, 0.5 * (blo + bhi))
        step = np.abs(tn - t)
        t = np.where(live, tn, t)
        live &= step > tol
    t = np.where(at_lo, lo, np.where(at_hi, hi, t))
    s = np.clip(np.concatenate([pitch * (t + c0 + j), [0.0, length]]), 0.0, length)  # rounding
    frac = np.concatenate([t, [-c0, lt - c0]])          # (angle - psi) / (2 pi handed), in turns
    dz = np.concatenate([pitch * (bt - t), [a, a - length]])
    ang = _TWO_PI * frac
    dist = np.sqrt((rho - coil_radius * np.cos(ang)) ** 2 + (coil_radius * np.sin(ang)) ** 2 + dz ** 2)
    return s, dist


def helix_closest_np(p, origin, u, v, w, coil_radius, pitch, length, phase, handed):
    """Exact closest point of the centre line to one point p (m, shape (3,)).

    Returns (s_star, dist, point): the parameter s* in [0, L] (m) minimising |p - c(s)| over the whole
    coil, that distance (m) and c(s*) (array (3,), m). The distance to the wire's surface is
    dist - WR. Every turn's convex arc is searched (see the module docstring), no reach cut-off.
    """
    s, dist = helix_candidates_np(p, origin, u, v, w, coil_radius, pitch, length, phase, handed)
    i = int(np.argmin(dist))
    s_star = float(s[i])
    th = handed * _TWO_PI * s_star / pitch + phase
    o, u, v, w = (np.asarray(q, dtype=float).reshape(3) for q in (origin, u, v, w))
    point = o + coil_radius * (math.cos(th) * u + math.sin(th) * v) + s_star * w
    return s_star, float(dist[i]), point


# ------------------------------------------------------------------------------------------------ taichi

@ti.func
def _dist2(rho, coil_radius, frac, dz):
    """Squared distance (m^2) from a point at radius rho to the centre line at ``frac`` turns from the
    point's angle and axial offset dz (the particle's own radial frame)."""
    ang = _TWO_PI * frac
    ex = rho - coil_radius * ti.cos(ang)
    ey = coil_radius * ti.sin(ang)
    return ex * ex + ey * ey + dz * dz


@ti.func
def helix_lower_bound(p, origin, w, coil_radius, length, wire_radius):
    """Lower bound (m) of the gap of p to the wire: the distance from p to the cylinder patch
    {rho = CR, 0 <= a <= L} that holds the centre line (thesis §5.5.1, step 1), minus WR.
    It is >= max(|rho - CR|, distance of a from [0, L]) - WR."""
    d = p - origin
    a = d.dot(w)
    r = d - a * w
    dr = ti.sqrt(r.dot(r)) - coil_radius
    dax = ti.max(0.0, ti.max(-a, a - length))
    return ti.sqrt(dr * dr + dax * dax) - wire_radius


@ti.func
def helix_gap_bound(p, origin, u, v, w, coil_radius, pitch, length, wire_radius, phase, handed, reach, skin):
    """Gap (m) of the point p to the surface of the coil's wire, the normal and the wire's surface point.

    p, origin: points (3-vectors, m); u, v, w: the coil's right-handed orthonormal frame (w the axis,
    :func:`helix_frame_np`); coil_radius CR, pitch P, length L, wire_radius WR (m); phase phi (rad);
    handed +1 or -1; reach (m): the answer is only wanted when gap < reach (say 1.05 x the particle
    radius). All floats of the runtime's default real type (f32 or f64; the literals follow it).

    Returns (gap, normal, point, bound): gap = |p - c(s*)| - WR with s* the exact global minimiser over
    [0, L]; normal = (p - c(s*)) / |p - c(s*)|, the unit vector along which the wire pushes the
    particle; point = c(s*) + WR normal. When gap >= reach: gap = HELIX_FAR (1e30), normal = w,
    point = p (the cylinder bound of step 1 rejects almost every particle before any trigonometry).
    Measured against :func:`helix_closest_np` (tests/test_wall_helix.py): f64 gap within 1e-16 m and
    normal within 1e-12; f32 within 4e-8 m and 6e-5. In f32 keep ``phase`` reduced to about
    [-pi, pi] (omega t mod 2 pi, formed in f64): an f32 angle of 1000 rad is only good to 6e-5 rad.

    skin (m, >= 0): the search also looks that much beyond the reach, and the fourth value returned,
    ``bound``, is a lower bound of the gap however far (the exact gap when it is below reach + skin):
    a caller may skip the wire for a particle until the particle and the wire together may have
    moved ``bound - reach`` (canister_walls.py). With skin 0 the other three values are those of
    :func:`helix_gap`.

    Algorithm (module docstring): 1. reject when the distance to the coil's cylinder patch minus WR
    >= reach; 2. only turns j whose convex arcs meet the axial window |s - a| <= sqrt(R^2 - (rho -
    CR)^2), R = reach + WR, can hold a point within R; 3. per arc (clipped to [0, L] and the window),
    the end value when f' does not change sign, else safeguarded Newton from the unfolded guess t_j,
    bisection when a step leaves the bracket or f'' <= 0, at most NEWTON_MAX steps; 4. the wire's
    ends when in the window; 5. the least squared distance below R^2 wins.
    """
    tol = ti.static(_newton_tol())
    gap = HELIX_FAR
    normal = w
    point = p
    d = p - origin
    a = d.dot(w)
    x = d.dot(u)
    y = d.dot(v)
    rho = ti.sqrt(x * x + y * y)
    dr = rho - coil_radius
    dax = ti.max(0.0, ti.max(-a, a - length))
    big_r = reach + skin + wire_radius
    r2 = big_r * big_r
    near = reach + wire_radius
    bound = reach + skin                     # nothing of the wire within reach + skin
    if dr * dr + dax * dax >= r2:
        bound = ti.sqrt(dr * dr + dax * dax) - wire_radius
    else:
        rax = ti.sqrt(ti.max(r2 - dr * dr, 0.0))
        at = a / pitch                       # particle's axial position, turns
        lt = length / pitch
        slo = ti.max(0.0, (a - rax) / pitch)  # axial window, turns, within [0, L / P]
        shi = ti.min(lt, (a + rax) / pitch)
        psi = ti.atan2(y, x)
        c0 = handed * (psi - phase) / _TWO_PI
        c0 = c0 - ti.floor(c0)               # t_j = j + c0, c0 in [0, 1)
        gamma = rho * coil_radius / (pitch * pitch)
        beta = _FOUR_PI2 * gamma
        h = 0.5
        if beta > 1.0:
            h = ti.acos(-1.0 / beta) / _TWO_PI
        best = r2
        best_frac = 0.0                      # (angle of c - psi) / (2 pi handed), turns
        best_dz = 0.0                        # a - s
        j0 = ti.cast(ti.ceil(slo - h - c0), ti.i32)
        j1 = ti.cast(ti.floor(shi + h - c0), ti.i32)
        for j in range(j0, j1 + 1):
            jf = j * 1.0
            lo = ti.max(-h, slo - c0 - jf)
            hi = ti.min(h, shi - c0 - jf)
            if lo <= hi:
                bt = at - c0 - jf
                t = ti.min(hi, ti.max(lo, 0.0))
                glo = _TWO_PI * gamma * ti.sin(_TWO_PI * lo) + lo - bt
                ghi = _TWO_PI * gamma * ti.sin(_TWO_PI * hi) + hi - bt
                if glo >= 0.0:
                    t = lo
                elif ghi <= 0.0:
                    t = hi
                else:
                    for _ in range(NEWTON_MAX):
                        g = _TWO_PI * gamma * ti.sin(_TWO_PI * t) + t - bt
                        gp = _FOUR_PI2 * gamma * ti.cos(_TWO_PI * t) + 1.0
                        if g < 0.0:
                            lo = t
                        else:
                            hi = t
                        tn = 0.5 * (lo + hi)
                        if gp > 0.0:
                            tnewton = t - g / gp
                            if tnewton >= lo and tnewton <= hi:   # inclusive: a converged step is 0
                                tn = tnewton
                        step = ti.abs(tn - t)
                        t = tn
                        if step <= tol:
                            break
                dz = pitch * (bt - t)
                f = _dist2(rho, coil_radius, t, dz)
                if f < best:
                    best = f
                    best_frac = t
                    best_dz = dz
        for e in ti.static(range(2)):        # the wire's ends s = 0, s = L (hemispherical caps)
            te = 0.0
            inside = a - rax <= 0.0
            if ti.static(e == 1):
                te = lt
                inside = a + rax >= length
            if inside:
                dz = pitch * (at - te)
                f = _dist2(rho, coil_radius, te - c0, dz)
                if f < best:
                    best = f
                    best_frac = te - c0
                    best_dz = dz
        if best < r2:
            bound = ti.sqrt(best) - wire_radius
        if best < near * near:
            er = u
            ep = v
            if rho > 0.0:
                er = (x * u + y * v) / rho
                ep = (x * v - y * u) / rho   # w x er
            ang = _TWO_PI * best_frac
            diff = (rho - coil_radius * ti.cos(ang)) * er - handed * coil_radius * ti.sin(ang) * ep + best_dz * w
            dist = ti.sqrt(best)
            normal = er                      # p on the centre line itself: any normal to it
            if dist > 0.0:
                normal = diff / dist
            gap = dist - wire_radius
            point = p - gap * normal
    return gap, normal, point, bound


@ti.func
def helix_gap(p, origin, u, v, w, coil_radius, pitch, length, wire_radius, phase, handed, reach):
    """Gap (m) of the point p to the surface of the coil's wire, the normal and the wire's surface point
    (:func:`helix_gap_bound` with no skin; its docstring has the arguments, the accuracy and the
    algorithm)."""
    gap, normal, point, _ = helix_gap_bound(p, origin, u, v, w, coil_radius, pitch, length, wire_radius, phase,
                                            handed, reach, 0.0)
    return gap, normal, point
