"""The host-side edits behind the Python API's :meth:`Simulation.set_state` and :meth:`Simulation.add`
(app/api.py): NumPy arrays written into an engine simulation's fields, and an engine simulation grown
by new particles from another one's current state. The API checks the arguments; these do the work."""
from __future__ import annotations

import dataclasses

import numpy as np

from ..engine import Particles
from ..engine import Simulation as _EngineSimulation
from ..engine.model import quat_axis_np, spherocylinder_inertia


def write_state(engine, particles: Particles, vals: dict) -> None:
    """Write the checked arrays ``vals`` (``position``, ``velocity``, ``angular_velocity``,
    ``orientation``: all N rows) into the current buffer of ``engine``'s state. A new velocity is also
    the leapfrog's half-step velocity; a new orientation turns the shaft; spin or orientation give the
    world-frame angular momentum L = I omega of the symmetric top. The caller rebuilds the lists."""
    st = engine.state
    b, npdt = st.buffer, st._np()
    p = particles
    if "orientation" in vals:
        q = vals["orientation"] / np.linalg.norm(vals["orientation"], axis=1, keepdims=True)
        st.quat.from_numpy(q.astype(npdt))
        st._set2(st.shaft, b, p.half_shaft[:, None] * quat_axis_np(q))
    if "position" in vals:
        st._set2(st.pos, b, vals["position"])
    if "velocity" in vals:
        st._set2(st.vel, b, vals["velocity"])
        st.vhalf.from_numpy(vals["velocity"].astype(npdt))
    if "angular_velocity" in vals or "orientation" in vals:
        w = vals.get("angular_velocity")
        if w is None:
            w = st.omega.to_numpy()[b].astype(float)
        ax = quat_axis_np(st.quat.to_numpy().astype(float))
        ip, ia = spherocylinder_inertia(p.radius, p.half_shaft, p.density)
        wa = np.sum(ax * w, axis=1, keepdims=True)
        st._set2(st.omega, b, w)
        st.angmom.from_numpy((ip[:, None] * (w - wa * ax) + ia[:, None] * wa * ax).astype(npdt))


def engine_with(old, new: Particles):
    """A new engine simulation holding ``old``'s particles in their current state and then ``new``'s,
    at ``old``'s time, lists built; returns it and ``old``'s alive mask. Positions, velocities, spins
    and ``alive`` carry over, contact springs start from zero. ParameterError (Model.validate) where a
    particle alive after the addition lies outside the walls or its species has no contact law."""
    p = old.model.particles
    m = new.n
    s = old.read()
    alive = s["alive"]
    keep = np.r_[alive, np.ones(m, bool)]
    # particles taken out may be anywhere, but not nowhere: a non-finite place becomes the origin
    xs = np.where(alive[:, None] | np.isfinite(s["position"]), s["position"], 0.0)
    cat = lambda a, b: np.concatenate([a, b])  # noqa: E731
    both = Particles(position=cat(xs, new.position), radius=cat(p.radius, new.radius),
                     half_shaft=cat(p.half_shaft, new.half_shaft), density=cat(p.density, new.density),
                     species=cat(p.species, new.species), tag=cat(p.tag, new.tag),
                     orientation=cat(s["orientation"], new.orientation),
                     velocity=cat(np.where(alive[:, None], s["velocity"], 0.0), new.velocity),
                     angular_velocity=cat(np.where(alive[:, None], s["angular_velocity"], 0.0),
                                          new.angular_velocity))
    # checked as a scene is (walls, species, time step), on the particles alive after the addition
    sub = Particles(position=both.position[keep], radius=both.radius[keep], half_shaft=both.half_shaft[keep],
                    density=both.density[keep], species=both.species[keep],
                    orientation=both.orientation[keep])
    dataclasses.replace(old.model, particles=sub).validate()
    model = dataclasses.replace(old.model, particles=both)
    sim = _EngineSimulation(model, validate=False)
    sim.time_origin = sim.time = old.time
    sim.state.alive.from_numpy(keep.astype(np.int32))
    sim.rebuild()
    return sim, alive
