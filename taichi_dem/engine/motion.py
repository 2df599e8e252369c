"""The motion pass of a :class:`taichi_dem.engine.simulation.Simulation`: per particle, gather the pair
forces of the step, add the walls' (planes and cylinder per shaft end, then coils and meshes), and
integrate (leapfrog on v_half and L_half, the quaternion by its series); flags a rebuild when a
particle has moved half the skin, and a non-finite value.

A mixin: the Simulation owns the fields (``state``, ``wall_xi``, ``flag``) and the switches
(``has_rods``, ``own_sums``, ``has_coils``, ``has_meshes``, ``has_sinks``, ``n_walls``, ``n_ends``).
The step's two passes are written down in simulation.py's docstring.
"""
import taichi as ti

from .contact import step_fraction_in_contact
from .integrate import is_finite, quat_axis, quat_rotate, symmetric_top_omega

# the walls' skip (MotionPassMixin.add_wall_forces): False looks at every plane and the cylinder at every
# step (the same forces); WALL_SKIP_SAFETY is the share of the free distance beyond 2 r (to the nearest
# of them) that a particle and the container may move before it looks again (the rest covers rounding)
WALL_SKIP = True
WALL_SKIP_SAFETY = 0.9


class MotionPassMixin:
    @ti.func
    def shaft_end(self, i, b, x, e: ti.template()):
        """End e (0: +a, 1: -a) of particle i's shaft at buffer b, and whether it is a separate contact
        point (a sphere has one end)."""
        end = x
        active = True
        if ti.static(self.has_rods):
            end = x + (1.0 - 2.0 * e) * self.state.shaft[b, i]
            if ti.static(e > 0):
                active = self.state.half_shaft[i] > 0.0
        return end, active

    @ti.func
    def step_velocities(self, i, b):
        """Velocity and angular velocity that moved particle i over the last step, into buffer b: the
        leapfrog's v_{n-1/2} and omega_{n-1/2} = I^-1 L_{n-1/2} (a rod's axis taken midway between the
        step's two shafts). They drive the tangential springs (contact.py)."""
        L = self.state.angmom[i]
        wh = L * self.state.inv_i_perp[i]
        if ti.static(self.has_rods):
            if self.state.half_shaft[i] > 0.0:
                ax = self.state.shaft[b, i] + self.state.shaft[1 - b, i]
                if ax.dot(ax) > 0.0:
                    wh = symmetric_top_omega(L, ax.normalized(), self.state.inv_i_perp[i], self.state.inv_i_axis[i])
        return self.state.vhalf[i], wh

    @ti.func
    def add_wall_forces(self, i, b, x, v, w, r, m, sp, off, wall_vel, t, dt, F, T):
        """F, T (force and torque on particle i) plus those of every wall it touches: planes and the
        cylinder per shaft end, then coils and mesh walls; updates the wall springs ``wall_xi`` (driven by
        the step's velocities, :meth:`step_velocities`).

        The planes and the cylinder are skipped while ``wall_slack[i]`` > 0 (``wall_skip``): then every
        shaft end is farther than 2 r from each of them, so none would touch it or reset its spring,
        and F, T and the springs are what they would be (the same bits). Each look sets the slack to
        WALL_SKIP_SAFETY of the nearest gap beyond 2 r, less a rounding margin;
        :meth:`advance_particle` takes off what the particle and the container then move."""
        vh, wh = self.step_velocities(i, b)
        look = True
        if ti.static(self.wall_skip):
            look = self.wall_slack[i] <= 0.0
        if look:
            F, T = self.add_plane_and_cylinder_forces(i, b, x, v, w, vh, wh, r, m, sp, off, wall_vel, t, dt, F, T)
        if ti.static(self.has_coils or self.has_meshes):   # spheres only (Model.validate)
            f, tq = self.canister_wall_forces(i, x, v, w, vh, wh, r, m, sp, t, dt)
            F += f
            T += tq
        return F, T

    @ti.func
    def add_plane_and_cylinder_forces(self, i, b, x, v, w, vh, wh, r, m, sp, off, wall_vel, t, dt, F, T):
        """F, T plus the forces of the planes and the cylinder on particle i (:meth:`add_wall_forces`);
        with ``wall_skip``, the slack of the skip from the nearest of them."""
        zero = ti.Vector([0.0, 0.0, 0.0])
        nearest = ti.cast(1e30, float)
        m_wall = m
        if ti.static(self.share_wall_mass):
            # a rod: the shaft ends in contact this step (as wall_contact will weigh them) share its mass
            n_touch = 0
            for e in ti.static(range(self.n_ends)):
                end, active = self.shaft_end(i, b, x, e)
                if active:
                    for wi in range(ti.static(self.n_walls)):
                        gap, n_, moves = self.wall_gap(wi, end, off, t)
                        if gap < 1.05 * r:
                            vw = zero
                            if moves:
                                vw = wall_vel
                            c = end - (r - 0.5 * (r - gap)) * n_
                            vn = (v + w.cross(c - x) - vw).dot(n_)
                            if step_fraction_in_contact(r - gap, vn, dt) > 0.0:
                                n_touch += 1
            if n_touch > 1:
                m_wall = m / n_touch
        for e in ti.static(range(self.n_ends)):
            end, active = self.shaft_end(i, b, x, e)
            if active:
                for wi in range(ti.static(self.n_walls)):
                    gap, n_, moves = self.wall_gap(wi, end, off, t)
                    if ti.static(self.wall_skip):
                        nearest = ti.min(nearest, self.wall_gap_floor(wi, end, off, gap))
                    slot = wi * ti.static(self.n_ends) + e
                    if gap < 1.05 * r:
                        vw = zero
                        vw_step = zero
                        if moves:
                            vw = wall_vel
                            vw_step = self.container_phase(t - 0.5 * dt)[1]
                        f, tq = self.wall_contact(i, slot, end, x, v, w, vh, wh, r, m_wall, sp, n_, gap, vw,
                                                  vw_step, dt)
                        F += f
                        T += tq
                    elif gap < 2.0 * r:
                        # leaving: a contact that ended cannot have moved a radius in one step
                        self.wall_xi[i, slot] = zero
        if ti.static(self.wall_skip):
            slack = -1.0
            if nearest > 2.0 * r:
                # f32 rounds a gap by a few units in the 7th digit of the coordinates: margin of 1e-5
                margin = 1e-5 * (r + ti.abs(x).max() + ti.static(self.wall_scale))
                if ti.static(self.has_rods):
                    margin += 1e-5 * self.state.half_shaft[i]
                slack = ti.static(WALL_SKIP_SAFETY) * (nearest - 2.0 * r) - margin
            self.wall_slack[i] = slack
        return F, T

    @ti.func
    def advance_particle(self, i, nb: ti.template(), c, b, dt, off, wall_vel, travel, ksteps: ti.template(), t,
                         direct: ti.template()):
        """Forces on particle i from buffer b, integrated into buffer 1 - b; t: the step's start time (s, f64);
        travel: how far the container moves over the step (:meth:`container_travel`).
        ``direct``: the pair pass summed the pairs owned by i's lower neighbours into ``nb.low_force``
        and ``nb.low_torque`` (:meth:`pair_pass`), read and cleared here, instead of the gather."""
        g = ti.Vector(self.gravity)
        if True:
            if self.state.alive[i]:
                x = self.state.pos[b, i]
                v = self.state.vel[b, i]
                w = self.state.omega[b, i]
                r = self.state.radius[i]
                m = self.state.mass[i]
                sp = self.state.species[i]
                F = m * g
                T = ti.Vector([0.0, 0.0, 0.0])
                h = nb.own_start[c, i]
                kmax = nb.count[c, i]
                if ti.static(self.own_sums):
                    # the pairs i owns were summed by the pair pass; then those owned by lower neighbours,
                    # summed from zero in increasing owner order (gathered here, or by the pair pass when
                    # ``direct``: the same sum to the bit), are added
                    F += nb.own_force[i]
                    T += nb.own_torque[i]
                    kmax = h
                low_f = ti.Vector([0.0, 0.0, 0.0])
                low_t = ti.Vector([0.0, 0.0, 0.0])
                if ti.static(direct):
                    if self.sums_here[i]:
                        low_f = nb.low_force[i]
                        low_t = nb.low_torque[i]
                        nb.low_force[i] = ti.Vector([0.0, 0.0, 0.0])
                        nb.low_torque[i] = ti.Vector([0.0, 0.0, 0.0])
                        kmax = 0
                for k in range(kmax):
                    owner = i
                    slot = k
                    sign = -1.0
                    if k < h:
                        owner = nb.idx[c, i, k]
                        slot = nb.rev[c, i, k]
                        sign = 1.0
                    if nb.result[owner, slot][6] > -1.0:   # -1: not evaluated (far apart)
                        res = nb.result[owner, slot]
                        f = sign * ti.Vector([res[0], res[1], res[2]])
                        if ti.static(self.own_sums):       # only lower owners here: body 2's torque
                            low_f += f
                            low_t += ti.Vector([res[3], res[4], res[5]])
                        else:                              # the common application point
                            F += f
                            T += self.min_image(ti.Vector([res[3], res[4], res[5]]) - x).cross(f)
                F += low_f
                T += low_t
                F, T = self.add_wall_forces(i, b, x, v, w, r, m, sp, off, wall_vel, t, dt, F, T)
                # --- integrate: semi-implicit Euler (leapfrog) on v_half and L_half; the velocities the
                # contacts see are estimated at the new time, v(t+dt) ~ v_half + dt/2 a, which makes
                # the velocity-dependent (damping) forces second-order accurate
                acc = F * self.state.inv_mass[i]
                v_half = self.state.vhalf[i] + dt * acc
                x_new = x + dt * v_half
                v_new = v_half + 0.5 * dt * acc
                L = self.state.angmom[i] + dt * T
                L_est = L + 0.5 * dt * T
                q = self.state.quat[i]
                w_new = L_est * self.state.inv_i_perp[i]
                if ti.static(self.has_rods):
                    ip = self.state.inv_i_perp[i]
                    ia = self.state.inv_i_axis[i]
                    w0 = symmetric_top_omega(L, quat_axis(q), ip, ia)
                    qh = quat_rotate(q, w0, 0.5 * dt)
                    wh = symmetric_top_omega(L, quat_axis(qh), ip, ia)
                    q = quat_rotate(q, wh, dt)
                    ax = quat_axis(q)
                    w_new = symmetric_top_omega(L_est, ax, ip, ia)
                    self.state.shaft[1 - b, i] = self.state.half_shaft[i] * ax
                else:
                    q = quat_rotate(q, L * self.state.inv_i_perp[i], dt)
                self.state.pos[1 - b, i] = x_new
                self.state.vel[1 - b, i] = v_new
                if ti.static(self.wall_skip):
                    # what the particle's shaft ends and the walls moved: the gaps' change is no larger
                    move = (x_new - x).norm() + travel
                    if ti.static(self.has_rods):
                        move += (self.state.shaft[1 - b, i] - self.state.shaft[b, i]).norm()
                    self.wall_slack[i] -= move
                if ti.static(self.has_sinks):
                    self.sink_check(i, x_new, t + dt)
                self.state.vhalf[i] = v_half
                self.state.omega[1 - b, i] = w_new
                self.state.angmom[i] = L
                self.state.quat[i] = q
                # distance moved since the build, plus what the rest of this launch may add
                disp = self.min_image(x_new - self.state.ref_pos[i]).norm() + ksteps * dt * v_new.norm()
                if ti.static(self.has_rods):
                    disp += ((self.state.shaft[1 - b, i] - self.state.ref_shaft[i]).norm()
                             + ksteps * dt * w_new.norm() * self.state.half_shaft[i])
                if disp > self.half_skin:
                    ti.atomic_or(self.flag[None], 1)
                if not is_finite(x_new.sum() + v_new.sum() + L.sum()):
                    ti.atomic_or(self.flag[None], 2)
            else:
                self.state.pos[1 - b, i] = self.state.pos[b, i]
                self.state.vel[1 - b, i] = self.state.vel[b, i]
                self.state.omega[1 - b, i] = self.state.omega[b, i]
                self.state.shaft[1 - b, i] = self.state.shaft[b, i]
