"""Read-out of a :class:`taichi_dem.engine.simulation.Simulation`, off the hot path: overlaps, contact counts and
elastic energy of the current state, energies, the run-time guard, NumPy views of the state.

A mixin: the Simulation owns the fields and the switches."""

import numpy as np
import taichi as ti

from .model import quat_axis_np, spherocylinder_inertia


MAX_OVERLAP_RATIO = 0.5     # check_health: the deepest overlap, in diameters of the particle
MAX_STEP_FRACTION = 0.1     # check_health: the farthest move in one step, in diameters of the particle


class RunawayError(FloatingPointError):
    """The state is no longer physical: runaway overlap or speed (see check_health)."""


class DiagnosticsMixin:
    @ti.func
    def pair_overlap(self, i, j, b):
        """Overlap (m) of the shafts' closest points for i < j at buffer b (eq 1.7)."""
        x2, y1, y2 = self.pair_points(i, j, b)
        return self.state.radius[i] + self.state.radius[j] - (y2 - y1).norm()

    @ti.func
    def spring_energy_t(self, xi, kn, cap):
        """Twice the energy (J) the tangential spring xi of a contact of normal stiffness kn can give back:
        k_t |xi|^2, or cap^2 / k_t where the spring pulls harder than the Coulomb cap (mu k_n xi_n) allows.
        A sliding contact's spring holds (f_t + c_t v_t) / k_t (the reset of contact.py, as LAMMPS'
        gran/hooke/history): its dashpot share never acts as a spring force, and counted as
        energy it showed up as a gain of up to 25 % at strongly damped, frictionless impacts."""
        kt = self.kt_over_kn * kn
        fs = ti.min(kt * ti.sqrt(xi.dot(xi)), cap)
        return fs * fs / kt

    @ti.kernel
    def _diagnose(self, nb: ti.template(), c: ti.i32, b: ti.i32, t: ti.f64):
        """Per particle: largest overlap (m), number of contacts and share of the springs' elastic energy
        (J) of the pairs and wall contacts as they stand; read-out only, not on the hot path."""
        off, wall_vel = self.container_phase(t)
        for i in range(self.n):
            omax = 0.0
            ncon = 0
            eel = 0.0
            if self.state.alive[i]:
                x = self.state.pos[b, i]
                r = self.state.radius[i]
                h = nb.own_start[c, i]
                for k in range(nb.count[c, i]):
                    owner = i
                    slot = k
                    if k < h:
                        owner = nb.idx[c, i, k]
                        slot = nb.rev[c, i, k]
                    j = nb.idx[c, owner, slot]
                    ov = self.pair_overlap(owner, j, b)
                    if ov > 0.0:
                        m1 = self.state.mass[owner]
                        m2 = self.state.mass[j]
                        kf, _, mu = self.pair_law(owner, j)
                        kn = m1 * m2 / (m1 + m2) * kf
                        eel += 0.25 * (kn * ov * ov + self.spring_energy_t(nb.xi[c, owner, slot], kn, mu * kn * ov))
                        omax = ti.max(omax, ov)
                        ncon += 1
                for e in ti.static(range(self.n_ends)):
                    end, active = self.shaft_end(i, b, x, e)
                    if active:
                        for wi in range(ti.static(self.n_walls)):
                            gap, n_, moves = self.wall_gap(wi, end, off, t)
                            ov = r - gap
                            if ov > 0.0:
                                kf, _, mu = self.wall_law(self.state.species[i])
                                kn = self.state.mass[i] * kf
                                xi = self.wall_xi[i, wi * ti.static(self.n_ends) + e]
                                eel += 0.5 * (kn * ov * ov + self.spring_energy_t(xi, kn, mu * kn * ov))
                                omax = ti.max(omax, ov)
                                ncon += 1
            self.state.overlap[i] = omax
            self.state.contacts[i] = ncon
            self.state.elastic[i] = eel

    def diagnose(self):
        """Fill state.overlap, state.contacts and state.elastic for the current state."""
        self._diagnose(self.nb, self.nb_cur, self.state.buffer, self.time)

    def check_health(self, state: dict | None = None, max_overlap_ratio: float = MAX_OVERLAP_RATIO,
                     max_step_fraction: float = MAX_STEP_FRACTION):
        """Raise RunawayError when some particle overlaps by more than ``max_overlap_ratio`` of its
        diameter, or moves more than ``max_step_fraction`` of its diameter in one step (a kinetic energy
        the contacts cannot resolve); the message names the worst particle, the step and the time.
        ``state``: a ``read()`` result to check (default: read now)."""
        s = self.read() if state is None else state
        d = 2 * self.model.particles.radius
        alive = s["alive"]
        ratio = np.where(alive, s["overlap"] / d, 0.0)
        i = int(np.argmax(ratio))
        if ratio[i] > max_overlap_ratio:
            raise RunawayError(f"runaway overlap at step {self.step_count} (t = {self.time:.6g} s): particle {i} "
                               f"overlaps by {ratio[i]:.2f} of its diameter (limit {max_overlap_ratio:g}); "
                               "a contact time too short for the time step, or particles created inside walls")
        move = np.where(alive, np.linalg.norm(s["velocity"], axis=1) * self.dt / d, 0.0)
        i = int(np.argmax(move))
        if not np.isfinite(move[i]) or move[i] > max_step_fraction:
            raise RunawayError(f"runaway kinetic energy at step {self.step_count} (t = {self.time:.6g} s): "
                               f"particle {i} moves {move[i]:.3g} of its diameter per step "
                               f"(limit {max_step_fraction:g}) at {np.linalg.norm(s['velocity'][i]):.4g} m/s"
                               f"{self._outside_domain(s['position'][i])}")
        if getattr(self, "has_meshes", False):
            self.check_mesh_capacity()

    def _outside_domain(self, x) -> str:
        """'' or, for a position outside the model's explicit domain (m), the words that say so: such a
        particle left its container through a gap in the walls or past every sink, and falls freely."""
        if self.model.domain is None:
            return ""
        lo, hi = (np.asarray(v, float) for v in self.model.domain)
        for k, name in enumerate("xyz"):
            if k < 2 and self.periodic[k] is not None:
                continue
            if x[k] < lo[k] or x[k] > hi[k]:
                side, edge = ("below", lo[k]) if x[k] < lo[k] else ("above", hi[k])
                return (f"; it is outside the model's domain ({name} = {x[k]:.4g} m, {side} {edge:.4g} m): it left "
                        "through a gap in the walls or past every sink")
        return ""

    def _nonfinite_message(self) -> str:
        s = self.state.read()
        bad = np.nonzero(~np.all(np.isfinite(np.concatenate([s["position"], s["velocity"]], axis=1)), axis=1))[0]
        i = int(bad[0]) if len(bad) else -1
        return (f"non-finite position or velocity at step {self.step_count} (t = {self.time:.6g} s), "
                f"first offending particle {i}")

    # ------------------------------------------------------------------ read-out
    def read(self) -> dict:
        """State as NumPy arrays; periodic positions wrapped into the cell."""
        self.diagnose()
        s = self.state.read()
        x = s["position"]
        for k in range(2):
            if self.periodic[k] is not None:
                o, L = self.periodic_origin[k], self.periodic[k]
                x[:, k] = o + np.mod(x[:, k] - o, L)
        s["time"] = self.time
        s["container_offset"] = np.array(self.container_motion(self.time)[0])
        return s

    def energies(self) -> dict:
        """Kinetic (translational, rotational), gravitational potential and elastic energy (J), from the
        velocities estimated at the current time."""
        self.diagnose()
        s = self.state.read()
        p = self.model.particles
        m = p.mass
        alive = s["alive"]
        v = s["velocity"][alive]
        w = s["angular_velocity"][alive]
        ip, ia = spherocylinder_inertia(p.radius, p.half_shaft, p.density)
        ax = quat_axis_np(s["orientation"][alive])
        wa = np.sum(w * ax, axis=1, keepdims=True)
        iw = ip[alive, None] * (w - wa * ax) + ia[alive, None] * wa * ax
        ekin = 0.5 * np.sum(m[alive] * np.sum(v ** 2, axis=1))
        erot = 0.5 * np.sum(np.sum(w * iw, axis=1))
        g = np.asarray(self.gravity)
        epot = -np.sum(m[alive] * (s["position"][alive] @ g))
        eel = float(np.sum(s["elastic"][alive]))
        return dict(kinetic=float(ekin), rotational=float(erot), potential=float(epot), elastic=eel,
                    total=float(ekin + erot + epot + eel))
