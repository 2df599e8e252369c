"""Contact forces of the current state, off the hot path: the pair list and the walls' share.

A mixin of :class:`taichi_dem.engine.simulation.Simulation`. :meth:`contact_readout` evaluates the
pair pass and the wall contacts once at the current positions and velocities, with the springs as
they stand, i.e. the contact forces the next step will apply, and leaves the state as it found it
(the tangential springs it advances are put back). The pair results land in the neighbour store's
``result`` slots (scratch: every step rewrites them), the wall forces in ``wall_force`` and
``wall_torque``.
"""
import numpy as np
import taichi as ti


class ReadoutMixin:
    # the read-out's own fields, rewritten by every read-out: not in checkpoints (Simulation.SCRATCH)
    READOUT_FIELDS = ("wall_force", "wall_torque")

    def setup_readout(self):
        self.wall_force = ti.Vector.field(3, self.real, shape=self.n)    # N, on each particle from the walls
        self.wall_torque = ti.Vector.field(3, self.real, shape=self.n)   # N m, about its centre

    @ti.kernel
    def _readout(self, nb: ti.template(), c: ti.i32, b: ti.i32, dt: float, t: ti.f64):
        off, wall_vel = self.container_phase(t)
        for i in range(self.n):
            self.pair_pass(i, nb, c, b, dt, False)
        for i in range(self.n):
            zero = ti.Vector([0.0, 0.0, 0.0])
            F = zero
            T = zero
            if self.state.alive[i]:
                F, T = self.add_wall_forces(i, b, self.state.pos[b, i], self.state.vel[b, i], self.state.omega[b, i],
                                            self.state.radius[i], self.state.mass[i], self.state.species[i], off,
                                            wall_vel, t, dt, zero, zero)
            self.wall_force[i] = F
            self.wall_torque[i] = T

    def contact_readout(self) -> dict:
        """The contacts of the current state as the next step applies them (NumPy, float64):

        - ``pairs`` (M, 2) int: particle indices i < j of each touching pair;
        - ``force`` (M, 3) N: the force on j from i (i feels minus it);
        - ``overlap`` (M,) m: r_i + r_j minus the distance of the closest shaft points (slightly
          negative for a contact that starts within the step);
        - ``point`` (M, 3) m: the common application point;
        - ``wall_force`` (N, 3) N, ``wall_torque`` (N, 3) N m: each particle's share from walls.
        """
        springs = (self.nb.xi.to_numpy(), self.wall_xi.to_numpy())
        try:
            self._readout(self.nb, self.nb_cur, self.state.buffer, self.dt, self.time)
            c = self.nb_cur
            res = self.nb.result.to_numpy().astype(float)
            idx = self.nb.idx.to_numpy()[c]
            start = self.nb.own_start.to_numpy()[c]
            count = self.nb.count.to_numpy()[c]
            wf = self.wall_force.to_numpy().astype(float)
            wt = self.wall_torque.to_numpy().astype(float)
        finally:
            self.nb.xi.from_numpy(springs[0])
            self.wall_xi.from_numpy(springs[1])
        k = np.arange(res.shape[1])
        sel = (k >= start[:, None]) & (k < count[:, None]) & (res[:, :, 6] > -1.0)
        sel &= (np.abs(res[:, :, :3]).sum(axis=2) > 0) | (res[:, :, 6] > 0)
        i, kk = np.nonzero(sel)
        j = idx[i, kk]
        r = res[i, kk]
        force, overlap = r[:, :3], r[:, 6]
        if self.own_sums:   # slots 3-5 hold j's torque: the point from the geometry, as the pair pass finds it
            s = self.state.read()
            x1 = s["position"][i]
            x2 = x1 + self.min_image_np(s["position"][j] - x1)
            y1, y2 = x1, x2
            if self.has_rods and len(i):       # the closest shaft points (§1.1)
                from .geometry import segment_closest_params_np
                a = self.state.shaft.to_numpy()[self.state.buffer].astype(float)
                st = np.array([segment_closest_params_np(x1[m], a[i[m]], x2[m], a[j[m]], self.parallel_sin2)
                               for m in range(len(i))])
                y1 = x1 + st[:, :1] * a[i]
                y2 = x2 + st[:, 1:] * a[j]
            d = y2 - y1
            dist = np.linalg.norm(d, axis=1)
            un = np.where(dist[:, None] > 0, d / np.maximum(dist, 1e-300)[:, None], [0.0, 0.0, 1.0])
            r1 = self.model.particles.radius[i]
            point = y1 + (r1 - 0.5 * overlap)[:, None] * un
        else:
            point = r[:, 3:6]
        return dict(pairs=np.stack([i, j], axis=1).astype(np.int64), force=force, overlap=overlap, point=point,
                    wall_force=wf, wall_torque=wt)

    def min_image_np(self, d: np.ndarray) -> np.ndarray:
        """Vectors d (M, 3) m to their nearest periodic image (host side, as ``min_image``)."""
        d = np.array(d, float)
        for k in range(2):
            L = self.periodic[k]
            if L is not None:
                d[:, k] -= L * np.round(d[:, k] / L)
        return d
