"""Particle-particle contacts of a :class:`taichi_dem.engine.simulation.Simulation`: the pair pass.

A mixin: the Simulation owns the fields (``state``, the contact tables ``kfac``, ``cfac``, ``mu``, the
neighbour store ``nb``) and the switches (``has_rods``, ``is_uniform_law``, ``own_sums``,
``clamp_normal``). Per pair: centres and closest shaft points (§1.1, :mod:`.geometry`), the contact
law of the pair's species, the force (eq 1.3-1.7, :mod:`.contact`) with its tangential spring in the
pair's list slot, and the force on body 2 stored for the motion pass to gather (or, with ``direct``,
added to body 2's sum where the worker computing the pair computes all of body 2's pairs).
"""
import taichi as ti

from .contact import contact_force, rolling_torque
from .geometry import segment_closest_params


class PairContactsMixin:
    @ti.func
    def pair_points(self, i, j, b):
        """Centres x1, x2 (x2 the periodic image nearest x1) and closest shaft points y1, y2 (§1.1), for
        the read-out (diagnostics.py); the pair pass does the same inline, culling far pairs first."""
        x1 = self.state.pos[b, i]
        x2 = x1 + self.min_image(self.state.pos[b, j] - x1)
        y1 = x1
        y2 = x2
        if ti.static(self.has_rods):
            a1 = self.state.shaft[b, i]
            a2 = self.state.shaft[b, j]
            s, t = segment_closest_params(x1, a1, x2, a2, ti.static(self.parallel_sin2))
            y1 = x1 + s * a1
            y2 = x2 + t * a2
        return x2, y1, y2

    @ti.func
    def pair_law(self, i, j):
        """k_n / m_eff (1/s^2), c_n / m_eff (1/s) and mu of the pair (i, j)."""
        kf = 0.0
        cf = 0.0
        mu = 0.0
        if ti.static(self.is_uniform_law):
            kf = self.uniform_law[0]
            cf = self.uniform_law[1]
            mu = self.uniform_law[2]
        else:
            sp1 = self.state.species[i]
            sp2 = self.state.species[j]
            kf = self.kfac[sp1, sp2]
            cf = self.cfac[sp1, sp2]
            mu = self.mu[sp1, sp2]
        return kf, cf, mu

    @ti.func
    def pair_contact(self, i, j, b, c, k, nb: ti.template(), dt, x1, a1, v1, w1, vh1, wh1, r1, m1,
                     direct: ti.template()):
        """Contact of the pair owned by i (body 1) with j > i (body 2), list slot k: stores the force on
        body 2 (and its torque, or the common application point) and the overlap; returns force and
        torque on body 1 (i). Body 1's centre, half shaft, velocity, spin, the velocity and spin of its
        last step (:meth:`step_velocities`), radius and mass come from the caller, read once for all of
        i's pairs. ``direct`` (:meth:`pair_pass`): for a body 2 marked in ``sums_here``, its force and
        torque are added to its sums ``nb.low_force``, ``nb.low_torque`` instead of the slot."""
        r2 = self.state.radius[j]
        reach = 1.05 * (r1 + r2)
        x2 = x1 + self.min_image(self.state.pos[b, j] - x1)
        y1 = x1
        y2 = x2
        leave = 2.25 * reach * reach     # a pair apart by less than this (squared) has its spring reset
        if ti.static(self.has_rods):
            # bounding spheres first: the closest shaft points are no nearer than the centres less both
            # half shafts, so a pair farther apart than that and the reach cannot touch (most listed pairs):
            # its d2 below is the centres' distance
            hsum = self.state.half_shaft[i] + self.state.half_shaft[j]
            dc = x2 - x1
            if dc.dot(dc) > (hsum + reach) * (hsum + reach):
                leave = (hsum + 1.5 * reach) * (hsum + 1.5 * reach)
            else:
                a2 = self.state.shaft[b, j]
                s, t = segment_closest_params(x1, a1, x2, a2, ti.static(self.parallel_sin2))
                y1 = x1 + s * a1
                y2 = x2 + t * a2
        dv = y2 - y1
        d2 = dv.dot(dv)
        ov = -1.0
        f1 = ti.Vector([0.0, 0.0, 0.0])
        t1 = ti.Vector([0.0, 0.0, 0.0])
        touching = d2 < reach * reach    # culled: d2 is the centres' distance, beyond the reach
        un = ti.Vector([0.0, 0.0, 1.0])   # coincident shafts: push apart along z, deterministic
        v2 = ti.Vector([0.0, 0.0, 0.0])
        if touching:
            dist = ti.sqrt(d2)
            ov = r1 + r2 - dist
            if dist > 1e-9 * (r1 + r2):
                un = dv / dist
            v2 = self.state.vel[b, j]
            if ti.static(not self.has_rods):
                # spheres: spin adds nothing along the normal, so the centres' approach speed decides
                # whether a contact can start within this step (step_fraction_in_contact > 0); if not,
                # its force is zero: skip it
                if ov < 0.0 and -ov >= 0.5 * dt * ti.abs((v2 - v1).dot(un)):
                    touching = False
                    ov = -1.0
        if touching:
            cp = y1 + (r1 - 0.5 * ov) * un       # common application point
            vr = (v2 + self.state.omega[b, j].cross(cp - x2)) - (v1 + w1.cross(cp - x1))
            vh2, wh2 = self.step_velocities(j, b)
            vr_step = (vh2 + wh2.cross(cp - x2)) - (vh1 + wh1.cross(cp - x1))
            m2 = self.state.mass[j]
            meff = m1 * m2 / (m1 + m2)
            kf, cf, mu = self.pair_law(i, j)
            kn = meff * kf
            cn = meff * cf
            fc, xi, wgt = contact_force(un, ov, vr, vr_step, nb.xi[c, i, k], kn, cn, self.kt_over_kn * kn,
                                        self.ct_over_cn * cn, mu, dt, ti.static(self.clamp_normal))
            nb.xi[c, i, k] = xi
            mr = ti.Vector([0.0, 0.0, 0.0])      # rolling resistance on body 1 (i); body 2 gets -mr
            if ti.static(self.rolling_mu > 0.0):
                mr = rolling_torque(w1 - self.state.omega[b, j], un, kn * ti.max(ov, 0.0), self.rolling_mu,
                                    r1 * r2 / (r1 + r2))
            if ti.static(self.own_sums):   # the gather needs body 2's force and torque only
                tj = (cp - x2).cross(fc) - mr
                if ti.static(direct) and self.sums_here[j]:  # j's sum over its lower owners, in their order
                    nb.low_force[j] = nb.low_force[j] + fc
                    nb.low_torque[j] = nb.low_torque[j] + tj
                else:
                    nb.result[i, k] = ti.Vector([fc[0], fc[1], fc[2], tj[0], tj[1], tj[2], ov, 0.0])
            else:
                nb.result[i, k] = ti.Vector([fc[0], fc[1], fc[2], cp[0], cp[1], cp[2], ov, 0.0])
            f1 = -fc
            t1 = (cp - x1).cross(f1) + mr
        else:
            if not (ti.static(direct) and self.sums_here[j]):
                nb.result[i, k][6] = -1.0
            if d2 < leave:
                # leaving: a pair that touched cannot get this far apart in one step (for a pair culled
                # by its bounding spheres, d2 and leave are the centres' distance and its bound)
                nb.xi[c, i, k] = ti.Vector([0.0, 0.0, 0.0])
        return f1, t1

    @ti.func
    def pair_pass(self, i, nb: ti.template(), c, b, dt, direct: ti.template()):
        """The pairs particle i owns (j > i), from buffer b: results into ``nb.result``, and i's own
        share of force and torque. ``direct``: for each j marked in ``sums_here`` no result slot; the
        pair's force and torque on j are added to j's ``nb.low_force`` and ``nb.low_torque``. Plain
        adds: the persistent kernel's plan (persistent.py :meth:`plan_direct_sums`) marks j only when
        one worker computes all of j's owners, in increasing order, so that j's sum runs over them in
        the order the gather of :meth:`advance_particle` sums their slots (the same value to the bit)."""
        fo = ti.Vector([0.0, 0.0, 0.0])
        to = ti.Vector([0.0, 0.0, 0.0])
        if self.state.alive[i]:
            x1 = self.state.pos[b, i]
            a1 = ti.Vector([0.0, 0.0, 0.0])
            if ti.static(self.has_rods):
                a1 = self.state.shaft[b, i]
            v1 = self.state.vel[b, i]
            w1 = self.state.omega[b, i]
            r1 = self.state.radius[i]
            m1 = self.state.mass[i]
            vh1, wh1 = self.step_velocities(i, b)
            for k in range(nb.own_start[c, i], nb.count[c, i]):
                j = nb.idx[c, i, k]
                if self.state.alive[j]:
                    f1, t1 = self.pair_contact(i, j, b, c, k, nb, dt, x1, a1, v1, w1, vh1, wh1, r1, m1,
                                               direct)
                    fo += f1
                    to += t1
                elif not (ti.static(direct) and self.sums_here[j]):
                    nb.result[i, k][6] = -1.0
        else:
            # taken out (a sink, or the API) since the last rebuild: its pairs are still listed, and a
            # neighbour gathering from them must not find the force of the step before
            for k in range(nb.own_start[c, i], nb.count[c, i]):
                nb.result[i, k][6] = -1.0
                nb.xi[c, i, k] = ti.Vector([0.0, 0.0, 0.0])
        if ti.static(self.own_sums):
            nb.own_force[i] = fo
            nb.own_torque[i] = to
