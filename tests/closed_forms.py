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
