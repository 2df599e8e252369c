"""The canister's walls seen by the particles (thesis ch. 5): the rotating helix coil, triangle meshes
and sinks.

A mixin of :class:`taichi_dem.engine.simulation.Simulation`. Each kind is a compile-time switch
(``has_coils``, ``has_meshes``, ``has_sinks``): a scene without them compiles none of this. Spheres
only (:meth:`Model.validate` refuses rods with coils or meshes). Every contact goes through the one
wall law of :meth:`ContainerMixin.wall_contact`, with the wall's surface velocity at the contact
(omega w x (point - origin) for a turning wall) in the relative velocity, and its own tangential
spring in ``wall_xi``: one slot per coil, ``MESH_SLOTS`` per mesh, matched to the contacts by their
normals so that a spring follows a contact that slides from one triangle to the next.
"""
import collections
import math

import numpy as np
import taichi as ti

from .diagnostics import RunawayError
from .moving_walls import MERGE_TOL
from .params import ParameterError
from .walls.helix import helix_frame_np, helix_gap_bound
from .walls.mesh import K as MESH_SLOTS
from .walls.mesh import MeshWall
from .walls.mesh_prep import MeshError, merge_vertices, prepare_mesh


# a coil as compile-time constants (tuples: what ti.static takes); lengths m, angles rad
CoilConst = collections.namedtuple("CoilConst", "origin u v w cr pitch length wr handed phase rot mu fn_max vmax")
# a particle farther from a coil's wire than its reach is skipped until it and the wire together may
# have moved that far (a skin like the neighbour lists'): the search looks this many wire radii beyond
# the reach for the gap it then starts from; COIL_SKIP False searches every step (same forces)
COIL_SKIN_WIRE_RADII = 1.0
COIL_SKIP = True
COIL_SKIP_SAFETY = 0.8     # the share of the free distance a skip may use (velocities are estimates)
# a mesh's motion: turning or not, axis point and direction, rotation; its first
# slot in wall_xi and in mesh_slot_normal; its box (body frame) grown by the largest reach
MeshConst = collections.namedtuple("MeshConst", "turns origin axis rot slot0 nslot0 box_lo box_hi")
SPRING_MATCH_COS = 0.7   # a contact keeps the spring of last step's contact whose normal is this close
# two contacts of one mesh whose normals are this close are one smooth surface tessellated (a sphere in the
# fold between two facets of a tube): only the deeper one acts, not twice the force; real corners (the
# canister's 40-90 degree ones) keep both
SMOOTH_FOLD_COS = 0.94


def rotation_static(rot) -> tuple:
    """A :class:`~taichi_dem.engine.moving_walls.Rotation` as compile-time constants:
    (omega rad/s, on_time s (-1: always), off_time s, start_time s, cycles (-1: for ever))."""
    if rot is None:
        return (0.0, -1.0, 0.0, 0.0, -1)
    return (float(rot.omega), float(rot.on_time) if rot.on_time is not None else -1.0, float(rot.off_time),
            float(rot.start_time), int(rot.cycles) if rot.cycles is not None else -1)


class CanisterWallsMixin:
    def setup_canister_walls(self, model):
        """Compile-time constants and fields of the coils, meshes and sinks; wall slots after the
        planes' and the cylinder's."""
        self.coils = []
        for c in model.coils:
            u, v, w = helix_frame_np(np.asarray(c.axis, float))
            self.coils.append(CoilConst(tuple(map(float, c.origin)), tuple(map(float, u)), tuple(map(float, v)),
                                        tuple(map(float, w)), float(c.coil_radius), float(c.pitch), float(c.length),
                                        float(c.wire_radius), float(c.handed), float(c.phase),
                                        rotation_static(c.rotation),
                                        -1.0 if c.friction is None else float(c.friction),
                                        -1.0 if c.yield_force is None else float(c.yield_force),
                                        abs(float(c.rotation.omega)) * (float(c.coil_radius) + float(c.wire_radius))
                                        if c.rotation is not None else 0.0))
        self.n_coils = len(self.coils)
        self.has_coils = self.n_coils > 0
        self.coil_slot0 = self.n_wall_slots
        self.coil_skip = bool(COIL_SKIP) and self.has_coils
        # m a particle may still move before its next search, per coil (0: search now)
        self.coil_slack = ti.field(self.real, shape=(self.n, max(1, self.n_coils)))
        self.coil_slack.fill(0)
        self.n_wall_slots += self.n_coils
        self.mesh_walls, self.mesh_consts = [], []
        r_max = float(model.particles.radius.max())
        for m in model.meshes:
            try:
                v, f = merge_vertices(m.vertices, m.faces, MERGE_TOL)
                prep = prepare_mesh(v, f, name=m.name)
            except MeshError as e:
                raise ParameterError(str(e)) from None
            cell = 2.1 * r_max                          # each cell lists the faces within 1.05 r_max of it
            lo = v.min(axis=0) - cell
            dims = np.maximum(1, np.ceil((v.max(axis=0) + cell - lo) / cell).astype(int))
            self.mesh_walls.append(MeshWall(prep, lo, cell, dims, 1.05 * r_max, real=self.real))
            axis = np.asarray(m.axis, float) / np.linalg.norm(m.axis)
            self.mesh_consts.append(MeshConst(m.rotation is not None,
                                              tuple(map(float, m.origin)), tuple(map(float, axis)),
                                              rotation_static(m.rotation), self.n_wall_slots,
                                              MESH_SLOTS * len(self.mesh_consts),
                                              tuple(map(float, v.min(axis=0) - 1.05 * r_max)),
                                              tuple(map(float, v.max(axis=0) + 1.05 * r_max))))
            self.n_wall_slots += MESH_SLOTS
        self.n_meshes = len(self.mesh_walls)
        self.has_meshes = self.n_meshes > 0
        # the normal of the contact each mesh slot's spring belongs to (zero: free)
        self.mesh_slot_normal = ti.Vector.field(3, self.real, shape=(self.n, max(1, MESH_SLOTS * self.n_meshes)))
        self.mesh_slot_normal.fill(0)
        self.sinks = [(tuple(map(float, s.lo)), tuple(map(float, s.hi))) for s in model.sinks]
        self.has_sinks = bool(self.sinks)
        self.removed_at = ti.field(ti.f64, shape=self.n)     # s; -1: not taken out by a sink
        self.removed_at.fill(-1.0)

    @ti.func
    def rotation_state(self, rot: ti.template(), t):
        """Angle turned since the start (rad, reduced modulo 2 pi, in f64 before the cast) and angular
        speed (rad/s) at time t (s, f64) of a rotation schedule (:func:`rotation_static`)."""
        omega, on, off, start, cycles = ti.static(rot)
        tau = t - start
        turned = ti.cast(0.0, ti.f64)
        speed = 0.0
        if tau >= 0.0:
            if ti.static(on < 0.0):
                turned = tau
                speed = omega
            else:
                period = ti.static(on + off)
                k = ti.floor(tau / period)
                rem = tau - k * period
                turned = k * on + ti.min(rem, on)
                if rem < on:
                    speed = omega
                if ti.static(cycles >= 0):
                    if k >= cycles:
                        turned = ti.cast(cycles * on, ti.f64)
                        speed = 0.0
        ang = omega * turned
        ang = ang - ti.floor(ang / (2.0 * math.pi)) * (2.0 * math.pi)
        return ti.cast(ang, float), ti.cast(speed, float)

    @ti.func
    def canister_wall_forces(self, i, x, v, w, vh, wh, r, m, sp, t, dt):
        """Force and torque on sphere i (centre x, velocity v, spin w, those of the last step vh, wh,
        radius r, mass m, species sp) from every coil and mesh at time t (a turning wall's surface
        velocity serves for the last step as well)."""
        F = ti.Vector([0.0, 0.0, 0.0])
        T = ti.Vector([0.0, 0.0, 0.0])
        zero = ti.Vector([0.0, 0.0, 0.0])
        if ti.static(self.has_coils):
            for ci in ti.static(range(self.n_coils)):
                c = ti.static(self.coils[ci])
                search = True
                if ti.static(self.coil_skip):
                    slack = self.coil_slack[i, ci]    # what is left after the moves up to this step's
                    if slack > 0.0:
                        search = False
                        self.coil_slack[i, ci] = slack - (v.norm() + c.vmax) * dt
                if search:
                    ang, speed = self.rotation_state(c.rot, t)
                    o = ti.Vector(c.origin)
                    ax = ti.Vector(c.w)
                    reach = 1.05 * r
                    gap, un, point, bound = helix_gap_bound(x, o, ti.Vector(c.u), ti.Vector(c.v), ax, c.cr, c.pitch,
                                                            c.length, c.wr, c.phase + ang, c.handed, reach,
                                                            ti.static(COIL_SKIN_WIRE_RADII * c.wr))
                    slot = ti.static(self.coil_slot0 + ci)
                    if gap < reach:
                        vw = speed * ax.cross(point - o)           # the wire's surface velocity
                        f, tq = self.wall_contact(i, slot, x, x, v, w, vh, wh, r, m, sp, un, gap, vw, vw, dt, c.mu,
                                                  c.fn_max)
                        F += f
                        T += tq
                    else:
                        self.wall_xi[i, slot] = zero               # off the wire: no spring
                        if ti.static(self.coil_skip):   # less this step's own move (it is the next step's x)
                            self.coil_slack[i, ci] = (ti.static(COIL_SKIP_SAFETY) * (bound - reach)
                                                      - (v.norm() + c.vmax) * dt)
        if ti.static(self.has_meshes):
            for mi in ti.static(range(self.n_meshes)):
                f, tq = self.mesh_forces(i, mi, x, v, w, vh, wh, r, m, sp, t, dt)
                F += f
                T += tq
        return F, T

    @ti.func
    def mesh_forces(self, i, mi: ti.template(), x, v, w, vh, wh, r, m, sp, t, dt):
        """Force and torque on sphere i from mesh mi: its contacts (one where the sphere touches an edge
        or a vertex shared by several triangles, :class:`MeshWall`), each with the wall law and a
        spring of its own. A contact takes the slot whose spring belonged to the contact of nearest
        normal last step (cos > SPRING_MATCH_COS), so a spring follows a contact across triangles; a slot no contact
        took is cleared. A face contact deeper than half the radius behind the face is a particle on
        the wall's other side (a thin plate such as the weir), not a contact; of two contacts whose normals
        are within ``SMOOTH_FOLD_COS`` only the deeper acts (a tessellated curved wall's fold)."""
        mc = ti.static(self.mesh_consts[mi])
        wall = self.mesh_walls[mi]
        F = ti.Vector([0.0, 0.0, 0.0])
        T = ti.Vector([0.0, 0.0, 0.0])
        o = ti.Vector(mc.origin)
        ax = ti.Vector(mc.axis)
        ang = 0.0
        speed = 0.0
        xb = x
        if ti.static(mc.turns):
            ang, speed = self.rotation_state(mc.rot, t)
            xb = o + rotate_about(x - o, ax, -ang)
        near = True                          # the mesh's box, grown by the reach: most particles are not
        for d in ti.static(range(3)):
            if xb[d] < mc.box_lo[d] or xb[d] > mc.box_hi[d]:
                near = False
        count = 0
        gaps = ti.Vector.zero(float, MESH_SLOTS)
        normals = ti.Matrix.zero(float, MESH_SLOTS, 3)
        points = ti.Matrix.zero(float, MESH_SLOTS, 3)
        if near:
            count, gaps, normals, points, _ = wall.contacts(xb, 1.05 * r)
        taken = ti.Vector([0] * MESH_SLOTS)
        for k in ti.static(range(MESH_SLOTS)):
            use = k < count and gaps[k] > -0.5 * r
            for j in ti.static(range(MESH_SLOTS)):
                if ti.static(j != k):
                    if j < count and (gaps[j] < gaps[k] or (gaps[j] == gaps[k] and j < k)):
                        nj = ti.Vector([normals[j, 0], normals[j, 1], normals[j, 2]])
                        nk = ti.Vector([normals[k, 0], normals[k, 1], normals[k, 2]])
                        if nj.dot(nk) > ti.static(SMOOTH_FOLD_COS):
                            use = False
            if use:
                un = ti.Vector([normals[k, 0], normals[k, 1], normals[k, 2]])
                q = ti.Vector([points[k, 0], points[k, 1], points[k, 2]])
                if ti.static(mc.turns):
                    un = rotate_about(un, ax, ang)
                    q = o + rotate_about(q - o, ax, ang)
                best = -1
                best_dot = ti.cast(SPRING_MATCH_COS, float)
                for s in ti.static(range(MESH_SLOTS)):
                    d = self.mesh_slot_normal[i, mc.nslot0 + s].dot(un)
                    if taken[s] == 0 and d > best_dot:
                        best = s
                        best_dot = d
                if best < 0:                         # a new contact: a free slot, spring from zero
                    for s in ti.static(range(MESH_SLOTS)):
                        if best < 0 and taken[s] == 0 and \
                                self.mesh_slot_normal[i, mc.nslot0 + s].norm_sqr() == 0.0:
                            best = s
                    if best < 0:
                        for s in ti.static(range(MESH_SLOTS)):
                            if best < 0 and taken[s] == 0:
                                best = s
                    for s in ti.static(range(MESH_SLOTS)):
                        if s == best:
                            self.wall_xi[i, mc.slot0 + s] = ti.Vector([0.0, 0.0, 0.0])
                for s in ti.static(range(MESH_SLOTS)):
                    if s == best:
                        taken[s] = 1
                        vw = ti.Vector([0.0, 0.0, 0.0])
                        if ti.static(mc.turns):
                            vw = speed * ax.cross(q - o)
                        f, tq = self.wall_contact(i, mc.slot0 + s, x, x, v, w, vh, wh, r, m, sp, un, gaps[k], vw, vw, dt)
                        F += f
                        T += tq
                        self.mesh_slot_normal[i, mc.nslot0 + s] = un
        for s in ti.static(range(MESH_SLOTS)):
            if taken[s] == 0:
                self.wall_xi[i, mc.slot0 + s] = ti.Vector([0.0, 0.0, 0.0])
                self.mesh_slot_normal[i, mc.nslot0 + s] = ti.Vector([0.0, 0.0, 0.0])
        return F, T

    def check_mesh_capacity(self):
        """Stop (RunawayError: the run ends with its frames and checkpoint) when a sphere touched more
        than K features of one mesh since the start: contacts beyond K would have been dropped."""
        for m, wall in zip(self.model.meshes, self.mesh_walls):
            if wall.overflow_count():
                raise RunawayError(f"mesh {m.name}: a sphere touched {wall.overflow_count()} of its features at "
                                   f"once by t = {self.time:.6g} s, more than the {MESH_SLOTS} contacts a sphere may "
                                   "have with one mesh (a mesh folded finer than the particles)")

    @ti.func
    def sink_check(self, i, x, t):
        """Take particle i out of the run (not alive, ``removed_at`` = t) if its centre x is in a sink."""
        for si in ti.static(range(len(self.sinks))):
            lo, hi = ti.static(self.sinks[si])
            if (x[0] >= lo[0] and x[0] <= hi[0] and x[1] >= lo[1] and x[1] <= hi[1] and x[2] >= lo[2]
                    and x[2] <= hi[2]):
                self.state.alive[i] = 0
                self.removed_at[i] = t

    def coil_angle(self, k: int, t: float) -> float:
        """Host-side angle (rad) of coil k at time t: its phase plus the rotation (as the kernels see it)."""
        c = self.model.coils[k]
        return float(c.phase + (c.rotation.angle(t) if c.rotation is not None else 0.0))


@ti.func
def rotate_about(vec, axis, ang):
    """``vec`` turned by ``ang`` (rad) about the unit ``axis`` (Rodrigues)."""
    c = ti.cos(ang)
    s = ti.sin(ang)
    return vec * c + axis.cross(vec) * s + axis * axis.dot(vec) * (1.0 - c)
