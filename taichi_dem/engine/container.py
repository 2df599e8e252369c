"""The container seen by the particles: wall gaps and contacts, and the vibration's phase.

A mixin of :class:`taichi_dem.engine.simulation.Simulation`, which owns the wall fields (``plane_*``,
``wall_xi``, ``cyl``), the contact tables and the switches (``is_uniform_law``, ``vibrating``, ...)."""

import math

import taichi as ti

from .contact import contact_force, rolling_torque
from .walls import cylinder_gap, plane_gap


class ContainerMixin:
    @ti.func
    def wall_law(self, sp):
        """k_n / m (1/s^2), c_n / m (1/s) and mu of species sp against the walls."""
        kf = 0.0
        cf = 0.0
        mu = 0.0
        if ti.static(self.is_uniform_law):
            kf = self.uniform_law[3]
            cf = self.uniform_law[4]
            mu = self.uniform_law[5]
        else:
            kf = self.wkfac[sp]
            cf = self.wcfac[sp]
            mu = self.wmu[sp]
        return kf, cf, mu

    @ti.func
    def wall_contact(self, i, slot, end, x, v, w, vh, wh, r, m, sp, un, gap, wall_vel, wall_vel_step, dt,
                     mu_set=-1.0, fn_max=-1.0):
        """Force and torque on particle i from one shaft end at distance ``gap`` from a wall (inward normal
        ``un``); v, w and wall_vel at the current time, vh, wh (:meth:`step_velocities`) and wall_vel_step
        over the last step (they drive the tangential spring, contact.py). ``mu_set`` (a number known
        when the step compiles): this wall's own Coulomb coefficient instead of the species' wall
        friction (< 0: none); ``fn_max`` (N, likewise known): the wall gives way at this normal force and
        pushes no harder (< 0: never)."""
        ov = r - gap
        f = ti.Vector([0.0, 0.0, 0.0])
        torque = ti.Vector([0.0, 0.0, 0.0])
        c = end - (r - 0.5 * ov) * un
        vr = v + w.cross(c - x) - wall_vel
        vr_step = vh + wh.cross(c - x) - wall_vel_step
        kf, cf, mu = self.wall_law(sp)
        if mu_set >= 0.0:                   # a constant at every call: folded away by the compiler
            mu = ti.cast(mu_set, float)
        kn = m * kf
        cn = m * cf
        fc, xi, wgt = contact_force(un, ov, vr, vr_step, self.wall_xi[i, slot], kn, cn, self.kt_over_kn * kn,
                                    self.ct_over_cn * cn, mu, dt, ti.static(self.clamp_normal), fn_max)
        self.wall_xi[i, slot] = xi
        f = fc
        torque = (c - x).cross(fc)
        if ti.static(self.wall_rolling_mu > 0.0):    # walls that do not turn (Model.validate)
            torque += rolling_torque(w, un, kn * ti.max(ov, 0.0), self.wall_rolling_mu, r)
        return f, torque

    @ti.func
    def wall_gap(self, wi, end, off, t):
        """Gap (m), inward normal and wall velocity flag of plane wi (wi = n_planes: the cylinder) at time
        t (s, f64; a gate plane is out of reach from its ``until`` on, a disc beyond its extent).
        A loop over wi at run time, not unrolled: unrolled walls (x 2 shaft ends x steps per launch)
        tripled the compile time for a few per cent of speed."""
        gap = 0.0
        n_ = ti.Vector([0.0, 0.0, 1.0])
        moves = 0
        if wi < ti.static(len(self.planes)):
            n_ = self.plane_normal[wi]
            p0, moves = self.plane_point_at(wi, off)
            gap = plane_gap(end, p0, n_)
            if ti.static(self.has_gates):
                if t >= self.plane_until_f[wi]:
                    gap = 1e30
            if ti.static(self.has_discs):
                d = end - p0
                if (d - d.dot(n_) * n_).norm() > self.plane_extent_f[wi]:
                    gap = 1e30
        else:
            if ti.static(self.has_cylinder):
                rel = end
                if ti.static(self.cyl[3] and self.vibrating):
                    rel = end - off      # the cylinder moves with the container: position and velocity
                    moves = 1
                gap, n_ = cylinder_gap(rel, self.cyl[0], self.cyl[1], self.cyl[2])
        return gap, n_, moves

    @ti.func
    def container_travel(self, off, t_next):
        """How far (m) the container moves from offset ``off`` to its offset at time ``t_next`` (s, f64):
        what the plane and cylinder walls' gaps may change by over the step, for the walls' skip
        (motion.py :meth:`add_wall_forces`). 0 for a container that does not vibrate."""
        travel = 0.0
        if ti.static(self.vibrating):
            off_next, vel_next = self.container_phase(t_next)
            travel = (off_next - off).norm()
        return travel

    @ti.func
    def wall_gap_floor(self, wi, end, off, gap):
        """A lower bound of wall wi's gap (m) for the walls' skip: ``gap`` (:meth:`wall_gap`) itself, or
        for a disc the whole plane's gap (a shaft end beyond the disc, at gap 1e30, may move back over
        it). A gate that is gone stays gone, so its 1e30 may stand."""
        g = gap
        if ti.static(self.has_discs):
            if wi < ti.static(len(self.planes)):
                p0, moves = self.plane_point_at(wi, off)
                g = plane_gap(end, p0, self.plane_normal[wi])
        return g

    @ti.func
    def plane_point_at(self, wi, off):
        """Plane wi's point (m) with the container at offset ``off``, and 1 if it moves with the
        container (0 if it stays)."""
        p0 = self.plane_point[wi]
        moves = 0
        if ti.static(self.vibrating):
            if self.plane_moves[wi]:
                p0 += off
                moves = 1
        return p0, moves

    @ti.func
    def time_at(self, step, dt64, t0):
        """Time (s, f64) of step number ``step``: the host's ``step_count * dt + time_origin``, the
        same operations, so every path sees the same container phase to the bit."""
        return ti.cast(step, ti.f64) * dt64 + t0

    @ti.func
    def container_phase(self, t):
        """Container displacement and velocity vectors at time t (s, f64) for the vibration."""
        off = ti.Vector([0.0, 0.0, 0.0])
        vel = ti.Vector([0.0, 0.0, 0.0])
        if ti.static(self.vibrating):
            amp, w, t0, dur = ti.static(self.vib_params)
            d = ti.Vector(ti.static(self.vib_dir))
            tau = t - t0
            if tau >= 0.0 and tau <= dur:
                # the phase reduced to [0, 2 pi) in f64, its sine in the kernels' float: SPIR-V (Vulkan)
                # has no 64-bit sine, and the reduction keeps f32's error at ~4e-7 rad at any time
                ph = w * tau
                ph = ph - ti.floor(ph / (2.0 * math.pi)) * (2.0 * math.pi)
                phf = ti.cast(ph, float)
                off = ti.cast(amp, float) * ti.sin(phf) * d
                vel = ti.cast(amp * w, float) * ti.cos(phf) * d
        return off, vel

    def container_motion(self, t: float):
        """Container offset (m) and velocity (m/s) as 3-vectors at time t (as the kernels see it)."""
        if self.model.vibration is None:
            return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        z, vz = self.model.vibration.offset_velocity(t)  # same formula as container_phase
        return tuple(z * c for c in self.vib_dir), tuple(vz * c for c in self.vib_dir)
