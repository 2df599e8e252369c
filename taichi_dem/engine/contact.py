"""Linear spring-dashpot contact with tangential history and Coulomb cap (thesis eq 1.3-1.7).

Parametrisation after Pournin, Liebling & Mocellin (PLM02), as in the thesis: per material
pair a restitution coefficient e, a contact duration t_c and a friction coefficient mu;
with m_eff = m_i m_j / (m_i + m_j) (wall: m_eff = m_i),

    k_n = m_eff (pi^2 + ln^2 e) / t_c^2,      c_n = -2 m_eff ln e / t_c,

so that an isolated normal impact lasts exactly t_c and rebounds with e (no clamping).
Tangential: k_t = kt_over_kn * k_n (default 2/7) and c_t = ct_over_cn * c_n (default 1/2,
the ratio the peers' ``bed`` scripts use: LAMMPS gamma_t = gamma_n / 2).
"""

import math

import taichi as ti


def stiffness_factor(restitution: float, contact_time: float) -> float:
    """k_n / m_eff in 1/s^2 for a pair with restitution e and contact time t_c (s)."""
    le = math.log(restitution)
    return (math.pi ** 2 + le * le) / contact_time ** 2


def damping_factor(restitution: float, contact_time: float) -> float:
    """c_n / m_eff in 1/s for a pair with restitution e and contact time t_c (s)."""
    return -2.0 * math.log(restitution) / contact_time


@ti.func
def step_fraction_in_contact(overlap, vn, dt):
    """Fraction of the step [t - dt/2, t + dt/2] during which the overlap is positive, the overlap
    taken linear in time (rate -vn): 1 for a lasting contact, 1/2 at the very first touch, 0 when
    the contact neither starts nor ends within the step. It weights the dashpot so that an impact
    starting or ending inside a step gets the damping impulse it would get in continuous time."""
    half = 0.5 * dt * ti.abs(vn)
    w = 1.0
    if overlap < half:
        w = ti.max(0.0, overlap / (dt * ti.abs(vn)) + 0.5)
    return w


@ti.func
def step_fraction_since_last(overlap, vn_step, dt):
    """Fraction of the last step [t - dt, t] during which the overlap was positive, the overlap taken
    linear in time at the rate -vn_step of that step (vn_step > 0: separating): 1 for a lasting
    contact, overlap / (|vn_step| dt) in the step it starts. It weights the tangential spring's
    increment, which is the tangential displacement of the contact points over the time in contact."""
    span = ti.abs(vn_step) * dt
    f = 0.0
    if overlap >= span:
        f = 1.0
    elif span > 0.0:
        f = ti.min(1.0, ti.max(0.0, (overlap + ti.max(vn_step, 0.0) * dt) / span))
    elif overlap > 0.0:
        f = 1.0
    return f


@ti.func
def contact_force(un, overlap, vr, vr_step, xi_old, kn, cn, kt, ct, mu, dt, clamp_normal: ti.template(), fn_max=-1.0):
    """Force on body 2 of a contact, the updated tangential spring, and the step fraction in contact.

    un: unit normal from body 1 to body 2; overlap: xi_n (m), eq 1.7, may be slightly negative
    for a contact that starts or ends within this step;
    vr: velocity of body 2's contact point relative to body 1's (m/s), eq 1.3, estimated at the current
    time (it drives the dashpots); vr_step: the same from the velocities that moved the bodies over the
    last step (the leapfrog's v_{n-1/2} and omega_{n-1/2}): the spring integrates the displacement
    the positions made, as the overlap does, which keeps the tangential oscillation as accurate as the
    normal one (0.1 % at dt = t_c / 50; with vr instead, 2-3 %);
    xi_old: tangential spring of the previous step (m), projected here on the plane normal to ``un``; kn, cn, kt, ct: N/m and N s/m; mu: Coulomb coefficient.
    Returns (f, xi_new, w): f = (k_n xi_n + w c_n dxi_n/dt) un + k_t xi_t + w c_t dxi_t/dt
    (eq 1.5-1.6, w from :func:`step_fraction_in_contact`), with ||f_t|| <= mu ||f_n||; on sliding
    the spring is reset to (f_t - w c_t dxi_t/dt) / k_t. w = 0: no contact (f = 0, xi_new = 0).
    fn_max >= 0: the normal force is capped there (a wall that gives way, :meth:`wall_contact`).
    """
    vn = vr.dot(un)
    w = step_fraction_in_contact(overlap, vn, dt)
    f = ti.Vector([0.0, 0.0, 0.0])
    xi = ti.Vector([0.0, 0.0, 0.0])
    if w > 0.0:
        fn = kn * ti.max(overlap, 0.0) - w * cn * vn
        if ti.static(clamp_normal):
            fn = ti.max(fn, 0.0)
        if fn_max >= 0.0:
            fn = ti.min(fn, fn_max)
        vt = vr - vn * un
        vs_n = vr_step.dot(un)
        vs = vr_step - vs_n * un
        # history projected into the current tangent plane (as LAMMPS gran/hooke/history), plus the
        # tangential displacement of the last step while in contact
        xi = xi_old - xi_old.dot(un) * un - step_fraction_since_last(overlap, vs_n, dt) * vs * dt
        ft = kt * xi - w * ct * vt
        ft2 = ft.dot(ft)
        cap = mu * ti.abs(fn)
        if ft2 > cap * cap:
            ft = ft * (cap / ti.sqrt(ft2))
            xi = (ft + w * ct * vt) / kt
        f = fn * un + ft
    return f, xi, w


@ti.func
def rolling_torque(w_rel, un, fn, mu_r, r_eff):
    """Rolling resistance on body 1 of a contact (N m): the constant directional torque of Ai et al.
    2011 (their model A; LIGGGHTS' ``rolling_friction cdt``), -mu_r fn r_eff w_t / |w_t|, w_t the part
    of the relative spin w_rel = w1 - w2 (rad/s) normal to the contact normal ``un`` (the twisting part
    about un is not resisted); fn: the elastic normal force k_n xi_n (N), r_eff (m). Body 2 gets its
    opposite. Zero while the bodies do not roll on each other."""
    wt = w_rel - w_rel.dot(un) * un
    m = ti.Vector([0.0, 0.0, 0.0])
    mag = wt.norm()
    if mag > 0.0 and fn > 0.0:
        m = -(mu_r * fn * r_eff / mag) * wt
    return m
