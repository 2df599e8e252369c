"""Closed forms of the linear spring-dashpot impact (PLM02 parametrisation, contact.py) shared by tests."""
import math


def scaled_impact(e: float, tc: float, alpha: float):
    """(restitution, contact time) of a linear spring-dashpot impact whose k_n and c_n are both alpha
    times those that give (e, t_c): m x'' = -alpha (k x + c x'). With L = ln e, k/m = (pi^2 + L^2)/t_c^2
    and c/m = -2 L / t_c: omega_d^2 = alpha (pi^2 + L^2)/t_c^2 - (alpha L / t_c)^2,
    t_c' = pi / omega_d, e' = exp(alpha L t_c' / t_c). alpha = 1 gives (e, t_c) back; a rod flat on the
    floor, its two end contacts each with k from the full mass, is alpha = 2."""
    le = math.log(e)
    wd = math.sqrt(alpha * (math.pi ** 2 + le * le) - (alpha * le) ** 2) / tc
    t = math.pi / wd
    return math.exp(alpha * le * t / tc), t


def capsule_by_slices(r: float, h: float, rho: float, n: int = 200_000):
    """(mass, I_perp, I_axis) of a capsule (points within r of the segment z in [-h, h]) about its centre,
    by slicing it normal to the axis, independently of eq 1.10: the slice at z is a disc of radius
    a(z) = sqrt(r^2 - max(|z| - h, 0)^2), dm = rho pi a^2 dz, dI_axis = dm a^2 / 2,
    dI_perp = dm (a^2 / 4 + z^2); midpoint rule on n slices (relative error ~1e-10 at n = 2e5)."""
    import numpy as np

    z = (np.arange(n) + 0.5) / n * 2 * (h + r) - (h + r)
    dz = 2 * (h + r) / n
    a2 = r * r - np.maximum(np.abs(z) - h, 0.0) ** 2
    dm = rho * math.pi * a2 * dz
    return float(dm.sum()), float((dm * (a2 / 4 + z * z)).sum()), float((dm * a2 / 2).sum())


def rod_tipping_on_its_cap(r: float, h: float, m: float, i_perp: float, th0: float, T: float, g: float = 9.81,
                           n: int = 5000):
    """A rod (radius r, half shaft h, mass m, I_perp) released from rest at th0 from the vertical, its
    lower cap rolling without slipping on a floor: th(T) and the centre's horizontal travel by RK4 on
    Lagrange's equation J th'' + J'/2 th'^2 = m g h sin th, J = I_perp + m ((r + h cos th)^2 + (h sin th)^2);
    x = r (th - th0) + h (sin th - sin th0)."""
    import numpy as np

    def acc(y):
        t, w = y
        J = i_perp + m * ((r + h * np.cos(t)) ** 2 + (h * np.sin(t)) ** 2)
        return np.array([w, (m * g * h * np.sin(t) + m * r * h * np.sin(t) * w * w) / J])

    y, dt = np.array([th0, 0.0]), T / n
    for _ in range(n):
        k1 = acc(y); k2 = acc(y + dt / 2 * k1); k3 = acc(y + dt / 2 * k2); k4 = acc(y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    th = float(y[0])
    return th, r * (th - th0) + h * (math.sin(th) - math.sin(th0))
