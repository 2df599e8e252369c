"""``impact``: one particle onto a plane or onto a second identical particle (thesis §2.4.4).

Drop mode (``speed = 0``): the particle is released at rest with its lowest point
``drop_height`` above the plane z = 0. Launch mode (``speed > 0``): it arrives at
``speed`` with ``incidence_deg`` from the normal, moving in the x-z plane, spinning at
``spin`` rad/s about y. Free flight is ballistic and exact, so the run starts just
before the first touch (gap ``start_gap``) with the velocity of the fall, and ends at
the apex of the rebound (plane) or once the two particles separate (particle target,
no gravity).

Observables: ``restitution_measured`` by thesis eq 2.5,
    eps = sqrt((r^2 (Theta_y/t_max)^2 + H_max g + 1/2 (Delta_x/t_max)^2) / (H0 g)),
with the rebound apex H_max of the centre of mass above its height at first touch, and the
in-plane spin and lateral speed of the rebound (constant in flight). In launch mode
H0 = speed^2 / (2 g). For the particle target eq 2.5 does not apply and
``restitution_measured`` is the normal restitution of the pair. Also ``normal_restitution``
(-v_n'/v_n), ``contact_duration`` (first touch to last release, zero crossings of the gap
interpolated linearly between steps), ``max_overlap``, ``rebound_velocity`` and
``rebound_angular_velocity`` (after the last contact), ``n_contacts`` (separate touches) and, for an
oblique impact (tangential speed v_t along x), ``tangential_restitution`` v_t'/v_t (of the relative
velocity for the particle target) and ``spin_ratio`` omega_y' R / v_t (particle 1's spin).
"""
from __future__ import annotations

import math

import numpy as np

from taichi_dem.engine.geometry import segment_distance_np
from taichi_dem.engine.model import G, ContactLaw, Model, Particles, Plane, quat_axis_np, quat_from_axis_np
from taichi_dem.engine.params import Param, ParameterError

from .base import Scene

PARAMS = (
    Param("shape", "sphere", "-", "particle shape", str, choices=("sphere", "rod")),
    Param("diameter", 0.0072, "m", "diameter D (the Mini cereal of Table 2.1)", float, 0.0, None, True),
    Param("length", 0.023, "m", "total rod length L = lambda + D (rods only)", float, 0.0, None, True),
    Param("density", 345.0, "kg/m^3", "particle density", float, 0.0, None, True),
    Param("restitution", 0.6, "-", "coefficient of restitution e", float, 0.0, 1.0, True),
    Param("contact_time", 1e-4, "s", "contact duration t_c", float, 0.0, None, True),
    Param("friction", 0.5, "-", "Coulomb coefficient (particle-particle and particle-wall)", float, 0.0, 10.0),
    Param("kt_over_kn", 2.0 / 7.0, "-", "tangential over normal stiffness", float, 0.0, 10.0, True),
    Param("clamp_normal", False, "-", "clamp the normal force at >= 0 (no attraction)", bool),
    Param("drop_height", 0.2, "m", "height of the lowest point above the plane at release (drop mode)", float, 0.0,
          None, True),
    Param("speed", 0.0, "m/s", "impact speed; > 0 selects launch mode", float, 0.0, 1000.0),
    Param("incidence_deg", 0.0, "deg", "angle of the impact velocity from the normal (0 = normal)", float, 0.0, 89.0),
    Param("spin", 0.0, "rad/s", "initial spin about y", float, -1e5, 1e5),
    Param("tilt_deg", 0.0, "deg", "rod axis to the horizontal, in the x-z plane", float, -90.0, 90.0),
    Param("target", "plane", "-", "what it hits", str, choices=("plane", "particle")),
    Param("steps_per_contact", 50, "-", "time step dt = contact_time / steps_per_contact", int, 10, 100000),
    Param("start_gap", 1e-4, "m", "gap at which the simulation starts", float, 0.0, 0.1, True),
    Param("max_time", 2.0, "s", "give up after this simulated time", float, 0.0, None, True),
)

PRESETS = {
    "quick": {},
    "glass_bead": dict(diameter=0.002, density=2500.0, restitution=0.9, contact_time=2e-5),
    "big": dict(diameter=0.0118, density=311.0),
    "rod": dict(shape="rod", diameter=0.0081, length=0.023, density=2450.0, tilt_deg=10.0),
    "head_on": dict(target="particle", speed=1.0),
    # Chung & Ooi 2011 test 4, sticking: e = 1, k_t/k_n = 2/7, v_t/v_n = 1/2 (26.57 deg), mu = 1 > (2/7)(1/2):
    # tangential_restitution -> 3/7, spin_ratio -> 10/7 (point contact, no gravity; here within ~0.6 %)
    "oblique": dict(speed=1.0, incidence_deg=math.degrees(math.atan(0.5)), friction=1.0, restitution=1.0),
}


def _geometry(v):
    r = v["diameter"] / 2
    h = 0.0
    if v["shape"] == "rod":
        if v["length"] < v["diameter"]:
            raise ParameterError(f"length={v['length']:g} m is shorter than diameter={v['diameter']:g} m")
        h = (v["length"] - v["diameter"]) / 2
    t = math.radians(v["tilt_deg"])
    axis = np.array([math.cos(t), 0.0, math.sin(t)])
    return r, h, axis


def _impact_velocity(v):
    if v["speed"] > 0:
        a = math.radians(v["incidence_deg"])
        return v["speed"] * np.array([math.sin(a), 0.0, -math.cos(a)])
    return np.array([0.0, 0.0, -math.sqrt(2 * G * max(v["drop_height"] - v["start_gap"], 0.0))])


def build(v: dict, rng) -> Model:
    r, h, axis = _geometry(v)
    q = quat_from_axis_np(axis[None])[0]
    vel = _impact_velocity(v)
    reach = h * abs(axis[2]) + r
    spin = np.array([0.0, v["spin"], 0.0])
    law = ContactLaw.uniform(1, v["restitution"], v["contact_time"], v["friction"], kt_over_kn=v["kt_over_kn"],
                             clamp_normal=v["clamp_normal"])
    dt = v["contact_time"] / v["steps_per_contact"]
    size = 2 * (h + r) + 0.01
    if v["target"] == "plane":
        pos = np.array([[0.0, 0.0, reach + v["start_gap"]]])
        parts = Particles(position=pos, radius=[r], half_shaft=[h], density=v["density"], species=0,
                          orientation=q[None], velocity=vel[None], angular_velocity=spin[None])
        return Model(particles=parts, contact=law, dt=dt, planes=[Plane((0, 0, 0), (0, 0, 1), False, "plane")],
                     domain=((-size, -size, -0.01), (size, size, size)), container={"floor": 0.0})
    # head-on: particle 2 at rest below, same orientation; no gravity
    pos = np.array([[0.0, 0.0, 2 * reach + v["start_gap"]], [0.0, 0.0, 0.0]])
    parts = Particles(position=pos, radius=[r, r], half_shaft=[h, h], density=v["density"], species=0,
                      orientation=np.vstack([q, q]), velocity=np.vstack([vel, np.zeros(3)]),
                      angular_velocity=np.vstack([spin, np.zeros(3)]))
    return Model(particles=parts, contact=law, dt=dt, gravity=(0.0, 0.0, 0.0),
                 domain=((-size, -size, -size), (size, size, 2 * size)))


def _gap(s, r, h, target):
    x = s["position"]
    ax = quat_axis_np(s["orientation"]) * h
    if target == "plane":
        return float(min(x[0, 2] + ax[0, 2], x[0, 2] - ax[0, 2]) - r)
    return segment_distance_np(x[0], ax[0], x[1], ax[1]) - 2 * r


def drive(ctx) -> dict:
    """Step until the rebound apex (plane) or separation (particle), tracking the contact."""
    sim, v = ctx.sim, ctx.values
    r, h, _ = _geometry(v)
    target = v["target"]
    dt = sim.dt
    s = sim.read()
    ctx.write_due()                  # the frame at t = 0; then every frame of the schedule on the way
    v_in = s["velocity"].copy()
    gap = _gap(s, r, h, target)
    t_first = t_last = None
    z_touch = None
    max_ov = 0.0
    n_touch = 0
    after = None
    released = False
    while sim.time < v["max_time"]:
        if gap > 0:
            bound = float(np.max(np.linalg.norm(s["velocity"], axis=1)
                                 + np.linalg.norm(s["angular_velocity"], axis=1) * (h + r))) + 1e-12
            if target == "particle":
                bound *= 2
            n = int(np.clip(0.5 * gap / (bound * dt), 1, 4096))
        else:
            n = 1
        t_prev, gap_prev = sim.time, gap
        sim.step(min(n, ctx.steps_to_next_output()))
        ctx.write_due()
        s = sim.read()
        gap = _gap(s, r, h, target)
        max_ov = max(max_ov, float(s["overlap"].max()))
        if gap_prev > 0 >= gap:                          # touch
            n_touch += 1
            tc = t_prev + (sim.time - t_prev) * gap_prev / (gap_prev - gap)
            if t_first is None:
                t_first = tc
                z_touch = float(s["position"][0, 2] - s["velocity"][0, 2] * (sim.time - tc))
        elif gap_prev <= 0 < gap:                        # release
            t_last = t_prev + dt * (-gap_prev) / (gap - gap_prev)
            released = True
            continue
        if released and gap > 0:
            # one step after the release: the velocity estimate no longer holds the last contact force
            after, released = s, False
        if after is not None and gap > 0:
            # a sphere's flight is ballistic: no contact before its apex, which is computed exactly
            if target == "plane" and (s["velocity"][0, 2] <= 0 or h == 0.0):
                break
            if target == "particle":
                rel = s["velocity"][0] - s["velocity"][1]
                if rel[2] > 0 and gap > 1e-3 * r:
                    break
    if after is None:
        raise RuntimeError(f"impact: no rebound within max_time={v['max_time']:g} s")
    # the frame at the apex (or the separation) is the run's final frame, written by the runner
    v_out = after["velocity"]
    w_out = after["angular_velocity"]
    vt_in = v_in[0, 0] - (v_in[1, 0] if target == "particle" else 0.0)
    vt_out = v_out[0, 0] - (v_out[1, 0] if target == "particle" else 0.0)
    tangential = {}
    if vt_in != 0.0:
        tangential = dict(tangential_restitution=float(vt_out / vt_in), spin_ratio=float(w_out[0, 1] * r / vt_in))
    if target == "plane":
        vn_in, vn_out = v_in[0, 2], v_out[0, 2]
        h0 = v["drop_height"] if v["speed"] == 0 else v["speed"] ** 2 / (2 * G)
        z_apex = float(s["position"][0, 2]) if s["velocity"][0, 2] <= 0 else float(
            s["position"][0, 2] + s["velocity"][0, 2] ** 2 / (2 * G))
        h_max = z_apex - z_touch
        eps2 = (r ** 2 * w_out[0, 1] ** 2 + h_max * G + 0.5 * v_out[0, 0] ** 2) / (h0 * G)
        restitution = math.sqrt(max(eps2, 0.0))
    else:
        vn_in = v_in[0, 2] - v_in[1, 2]
        vn_out = v_out[0, 2] - v_out[1, 2]
        restitution = -vn_out / vn_in
    return dict(restitution_measured=restitution, normal_restitution=float(-vn_out / vn_in),
                contact_duration=float(t_last - t_first), max_overlap=max_ov,
                rebound_velocity=v_out[0].tolist(), rebound_angular_velocity=w_out[0].tolist(),
                n_contacts=n_touch, prescribed_restitution=v["restitution"], prescribed_contact_time=v["contact_time"],
                **tangential)


SCENE = Scene(name="impact", summary="one sphere or rod dropped or launched onto a plane or a second particle (eq 2.5)",
              params=PARAMS, presets=PRESETS, build=build, duration=lambda v: v["max_time"], drive=drive,
              thesis="§2.4.4")
