"""The DEM step, written down once.

Per step (two passes over the particles, reading buffer b and writing 1 - b). On the CPU one launch
of the persistent kernel (persistent.py) runs many steps and the rebuilds between them, its workers
separated by barriers; on a GPU (or with ``TAICHI_DEM_PERSISTENT=0``) each pass is a parallel loop,
``steps_per_launch`` steps per launch and the rebuild its own launch::

    if some particle may have moved more than skin/2 since the last build:
        wrap periodic positions; cell sort (count -> prefix sum -> scatter);
        rebuild the sorted neighbour lists, carry the tangential springs      # neighbours.py
    for each particle i (parallel), pair pass:
        for each neighbour j > i (i owns the pair): closest shaft points (§1.1), contact force
            (eq 1.3-1.7, contact.py) -> force and torque on j in i's slot, i's own share summed on
            the fly; rods: pairs beyond their bounding spheres culled first; spheres: pairs whose
            contact cannot start within the step skipped
    for each particle i (parallel), motion pass:
        F = m g + own share, T = own torque; gather the pairs owned by lower neighbours (+f)
        for each wall and shaft end: wall contact (§1.2) with the wall's velocity; spheres: the coils
            and mesh walls at their angle at time t (canister_walls.py)
        v_half += dt F / m;  x += dt v_half;  v = v_half + dt/2 F / m   # leapfrog; v is what contacts see
        L += dt T;  q <- exp(omega(L, q_half) dt) q;  omega = I^-1 L      # world-frame angular momentum
        flag a rebuild if |x - x_ref| + |a - a_ref| (+ what this launch may add) > skin/2;
        flag non-finite values; a particle whose centre is in a sink is taken out (removed_at = t)
    t += dt; guard, observers and writers on the host every so often (runner.py, diagnostics.py)

Features are compile-time switches read with ``ti.static`` on the instance: rods
(segment geometry, rod rotation), periodic x / y, planes, gates, cylinder, moving walls, clamp,
coils, meshes, sinks.
A sphere-only scene compiles none of the rod code.
"""

import math
import os

import numpy as np
import taichi as ti

from . import runtime
from .canister_walls import CanisterWallsMixin
from .cells import CellGrid, NeighbourStore
from .container import ContainerMixin
from .diagnostics import DiagnosticsMixin, RunawayError  # noqa: F401  (re-exported)
from .errors import WorkersStalled
from .geometry import PARALLEL_SIN2
from .integrate import is_finite, quat_axis, quat_rotate, symmetric_top_omega
from .model import Model
from .neighbours import CapacityError, NeighbourListsMixin  # noqa: F401  (re-exported)
from .pairs import PairContactsMixin
from .phases import PhaseTimingMixin
from .persistent import PersistentStepMixin, barrier_spins, persistent_wanted, stalled_message
from .readout import ReadoutMixin
from .state import State


@ti.data_oriented
class Simulation(PairContactsMixin, NeighbourListsMixin, PersistentStepMixin, ContainerMixin, CanisterWallsMixin,
                 DiagnosticsMixin, ReadoutMixin, PhaseTimingMixin):
    """A :class:`Model` on Taichi fields. Call :func:`taichi_dem.engine.runtime.init` first."""

    # fields rewritten before they are read (the step kernels' counters and flags): not in checkpoints
    SCRATCH = ("halt", "probe_fail", "run_info", "stalled", "steps_run", "sync", "work", *ReadoutMixin.READOUT_FIELDS)
    # how this process runs the steps (backend, threads), not the state: a checkpoint written on one
    # backend resumes on another with the choices of the one it resumes on
    HOW_IT_RUNS = ("launch_batch", "max_steps_per_launch", "n_segments", "persistent", "serial",
                   "steps_per_launch", "workers")

    def __init__(self, model: Model, steps_per_launch: int | None = None, force_rod_code: bool = False,
                 persistent: bool | None = None, validate: bool = True):
        """validate: False skips :meth:`Model.validate` (the caller checked; e.g. particles taken out of a
        run, which may lie outside the walls, carried into a larger simulation)."""
        if runtime.current() is None:
            raise RuntimeError("call taichi_dem.engine.runtime.init() before building a Simulation")
        if validate:
            model.validate()
        self.model = model
        self.real = runtime.real_dtype()
        self.precision = runtime.current()["precision"]
        p = model.particles
        self.n = p.n
        self.dt = float(model.dt)
        self.time = 0.0
        self.step_count = 0
        self.rebuilds = 0
        # --- compile-time feature switches -----------------------------------------
        self.has_rods = model.has_rods or bool(force_rod_code)   # force: benchmark of the switch
        self.periodic = tuple(model.periodic)
        self.is_periodic = (self.periodic[0] is not None, self.periodic[1] is not None, False)
        self.periodic_origin = tuple(model.periodic_origin)
        self.planes = [(tuple(map(float, w.point)), tuple(float(c) / math.sqrt(sum(x * x for x in w.normal))
                                                          for c in w.normal), bool(w.moves)) for w in model.planes]
        self.plane_until = [float(w.until) if w.until is not None else math.inf for w in model.planes]
        self.has_gates = any(u < math.inf for u in self.plane_until)
        self.plane_extent = [float(w.extent) if w.extent is not None else math.inf for w in model.planes]
        self.has_discs = any(e < math.inf for e in self.plane_extent)
        self.has_cylinder = model.cylinder is not None
        cyl = model.cylinder
        self.cyl = (float(cyl.centre[0]), float(cyl.centre[1]), float(cyl.radius), bool(cyl.moves)) if cyl else None
        self.vibrating = model.vibration is not None
        vib = model.vibration
        if vib is not None:
            self.vib_params = (float(vib.amplitude), 2 * math.pi * float(vib.frequency), float(vib.start_time),
                               float(vib.duration) if vib.duration is not None else 1e300)
            dn = np.asarray(vib.direction, float)
            self.vib_dir = tuple(map(float, dn / np.linalg.norm(dn)))
        on_cpu = runtime.current()["arch"] == "cpu"
        # tiny scenes on a CPU: no thread-pool dispatch. Never on a GPU, where a serial loop is one thread
        self.serial = on_cpu and self.n < 512
        # the pair pass also sums the owner's share, so the gather reads half the slots (256 rods: the
        # motion pass 120 -> 68 us a step). Rods once kept the plain gather (every slot, the common
        # point stored): the summed variant tripped an assertion in LLVM 15's SLP vectorizer inside
        # Taichi 1.7.4 (f64); with the pair pass as it is now it compiles (tests/test_persistent.py
        # steps rods in f64 on both paths). The switch and the plain gather stay, as the way back
        # should a Taichi or LLVM version trip over it again
        self.own_sums = True
        # fused steps save launches but multiply the compile time (4 steps: 2-3x for spheres, ~10x for
        # rods; the canister's coil and mesh walls: the 4-step kernel took over 8 min to compile on
        # lavapipe, the 1-step one under 2): only where launches are what costs, i.e. sphere scenes
        # with plane and cylinder walls
        heavy_walls = bool(model.coils) or bool(model.meshes)
        self.steps_per_launch = int(steps_per_launch if steps_per_launch else
                                    (1 if self.serial or self.has_rods or heavy_walls else 4))
        # CPU: many steps per launch, workers separated by barriers (persistent.py); the launch path
        # above stays for GPUs and as the fallback
        self.persistent = persistent_wanted(on_cpu, persistent)
        threads = int(ti.lang.impl.current_cfg().cpu_max_num_threads) if on_cpu else 1
        # never more workers than cores: a worker waiting at a barrier spins, and one whose core is
        # taken by another worker would make every barrier wait for the scheduler
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
        self.workers = 1 if self.serial else max(1, min(threads, cores))
        # the launch path: launches queued before the host reads the device (a sync on a GPU)
        self.launch_batch = 1 if on_cpu else 32
        self.max_steps_per_launch = int(min(20000, max(16, 2_000_000 // max(1, self.n))))   # ~1 s
        self.sync = ti.field(ti.i32, shape=())
        self.probe_fail = ti.field(ti.i32, shape=())
        self.stalled = ti.field(ti.i32, shape=())        # persistent kernel: a barrier waited too long
        self.barrier_spins = barrier_spins()
        self.run_info = ti.field(ti.i32, shape=4)
        self.n_segments = (self.workers + 1) // 2   # persistent kernel: blocks shared by worker pairs
        self.work = ti.field(ti.i64, shape=(2, self.n_segments))   # its block counters, per phase parity
        self.time_origin = 0.0
        self.clamp_normal = bool(model.contact.clamp_normal)
        self.n_ends = 2 if self.has_rods else 1
        self.n_walls = len(self.planes) + (1 if self.has_cylinder else 0)
        self.n_wall_slots = self.n_walls * self.n_ends
        self.setup_canister_walls(model)     # coils, meshes, sinks (container.py): more wall slots
        self.gravity = tuple(map(float, model.gravity))
        self.parallel_sin2 = PARALLEL_SIN2[self.precision]
        self.kt_over_kn = float(model.contact.kt_over_kn)
        self.ct_over_cn = float(model.contact.ct_over_cn)
        # --- state and tables --------------------------------------------------------
        self.state = State(model, self.real)
        kf, cf, mu, wkf, wcf, wmu = model.contact.tables()
        # one material everywhere: the law's factors are compile-time constants (no table lookups)
        self.uniform_law = None
        if all(np.all(t == t.flat[0]) for t in (kf, cf, mu)) and all(np.all(t == t.flat[0]) for t in (wkf, wcf, wmu)):
            self.uniform_law = tuple(float(t.flat[0]) for t in (kf, cf, mu, wkf, wcf, wmu))
        self.is_uniform_law = self.uniform_law is not None
        s = kf.shape[0]
        self.kfac = ti.field(self.real, shape=(s, s))
        self.cfac = ti.field(self.real, shape=(s, s))
        self.mu = ti.field(self.real, shape=(s, s))
        self.wkfac = ti.field(self.real, shape=s)
        self.wcfac = ti.field(self.real, shape=s)
        self.wmu = ti.field(self.real, shape=s)
        npdt = np.float64 if self.real == ti.f64 else np.float32
        for f, v in ((self.kfac, kf), (self.cfac, cf), (self.mu, mu), (self.wkfac, wkf), (self.wcfac, wcf),
                     (self.wmu, wmu)):
            f.from_numpy(np.asarray(v, npdt))
        self.wall_xi = ti.Vector.field(3, self.real, shape=(self.n, max(1, self.n_wall_slots)))
        npl = max(1, len(self.planes))
        self.plane_point = ti.Vector.field(3, self.real, shape=npl)
        self.plane_normal = ti.Vector.field(3, self.real, shape=npl)
        self.plane_moves = ti.field(ti.i32, shape=npl)
        self.plane_until_f = ti.field(ti.f64, shape=npl)     # s; +inf: for ever
        self.plane_until_f.from_numpy(np.array((self.plane_until or [math.inf])[:npl], np.float64))
        self.plane_extent_f = ti.field(self.real, shape=npl)   # m; a huge value: infinite
        self.plane_extent_f.from_numpy(np.minimum(np.array((self.plane_extent or [math.inf])[:npl]), 1e30).astype(npdt))
        if self.planes:
            self.plane_point.from_numpy(np.array([p[0] for p in self.planes], npdt))
            self.plane_normal.from_numpy(np.array([p[1] for p in self.planes], npdt))
            self.plane_moves.from_numpy(np.array([int(p[2]) for p in self.planes], np.int32))
        self.wall_xi.fill(0)
        self.flag = ti.field(ti.i32, shape=())   # bit 0: rebuild needed, bit 1: non-finite value seen
        self.halt = ti.field(ti.i32, shape=())   # the launch path: the flag as a launch found it
        self.steps_run = ti.field(ti.i32, shape=())   # the launch path: steps done since the host reset it
        self.setup_readout()
        # --- neighbour search ----------------------------------------------------------
        br = p.bounding_radius
        # default skin: a fifth of the mean bounding diameter (a rod's tips sweep further than its
        # centre moves, so a skin sized by the shaft radius alone rebuilds every few steps)
        self.skin = float(model.skin if model.skin is not None else 0.2 * 2 * float(np.mean(br)))
        self.half_skin = 0.5 * self.skin
        cell = 2 * float(br.max()) + self.skin
        lo, hi = self._domain(model, cell)
        self.grid = CellGrid(self.n, lo, hi, cell, self.periodic, self.periodic_origin, self.real, self.serial)
        self.bound_r = ti.field(self.real, shape=self.n)
        self.bound_r.from_numpy(br.astype(npdt))
        cap = model.neighbour_capacity or self._guess_capacity(p)
        self.nb = NeighbourStore(self.n, cap, self.real)
        self.nb_cur = 0
        self.capacity_growths = 0
        if self.persistent and not self.workers_run_together():
            import warnings
            warnings.warn("taichi-dem: Taichi's thread pool did not run the step workers concurrently; "
                          "using one kernel launch per step instead (slower)", RuntimeWarning)
            self.persistent = False
        self.rebuild()

    # ------------------------------------------------------------------ set-up helpers
    @staticmethod
    def _domain(model: Model, cell: float):
        if model.domain is not None:
            lo, hi = (np.asarray(v, float) for v in model.domain)
        else:
            x = model.particles.position
            lo, hi = x.min(axis=0) - cell, x.max(axis=0) + cell
        return lo, hi

    def _guess_capacity(self, p) -> int:
        """Initial neighbour slots per particle (grown on overflow, at the cost of a recompile: ~15 s for
        the canister). Spheres: 16 when of one size; a big sphere among small ones has more neighbours,
        about as the square of the size ratio where they pack on it (3:1 of the canister's mix: 80)."""
        if not self.has_rods:
            ratio = float(p.radius.max() / p.radius.min())
            return int(min(96, 16 + 16 * (ratio - 1.0) ** 2))
        ratio = float((p.bounding_radius / p.radius).max())
        return int(min(256, 16 + 12 * ratio ** 2))

    # ------------------------------------------------------------------ small Taichi helpers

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

    @ti.kernel
    def _advance(self, nb: ti.template(), c: ti.i32, b: ti.i32, dt: float, step0: ti.i64, dt64: ti.f64,
                 t0: ti.f64, ksteps: ti.template()):
        """``ksteps`` steps, two parallel loops each (the launch path: GPUs, and CPUs without the
        persistent kernel of persistent.py). A launch that finds the rebuild (or non-finite) flag raised
        does nothing, so that the host can queue several launches and read the device once after them
        (:meth:`step`); ``steps_run`` counts the steps done."""
        self.halt[None] = self.flag[None]     # serial, before the loops: one decision for the launch
        for sub in ti.static(range(ksteps)):
            bb = (b + sub) % 2
            t = self.time_at(step0 + sub, dt64, t0)
            off, wall_vel = self.container_phase(t)
            ti.loop_config(serialize=ti.static(self.serial))
            for i in range(self.n):
                if self.halt[None] == 0:
                    self.pair_pass(i, nb, c, bb, dt)
            ti.loop_config(serialize=ti.static(self.serial))
            for i in range(self.n):
                if self.halt[None] == 0:
                    self.advance_particle(i, nb, c, bb, dt, off, wall_vel, ksteps, t)
        if self.halt[None] == 0:
            self.steps_run[None] += ksteps

    @ti.func
    def add_wall_forces(self, i, b, x, v, w, r, m, sp, off, wall_vel, t, dt, F, T):
        """F, T (force and torque on particle i) plus those of every wall it touches: planes and the
        cylinder per shaft end, then coils and mesh walls; updates the wall springs ``wall_xi`` (driven by
        the step's velocities, :meth:`step_velocities`)."""
        zero = ti.Vector([0.0, 0.0, 0.0])
        vh, wh = self.step_velocities(i, b)
        for e in ti.static(range(self.n_ends)):
            end, active = self.shaft_end(i, b, x, e)
            if active:
                for wi in range(ti.static(self.n_walls)):
                    gap, n_, moves = self.wall_gap(wi, end, off, t)
                    slot = wi * ti.static(self.n_ends) + e
                    if gap < 1.05 * r:
                        vw = zero
                        vw_step = zero
                        if moves:
                            vw = wall_vel
                            vw_step = self.container_phase(t - 0.5 * dt)[1]
                        f, tq = self.wall_contact(i, slot, end, x, v, w, vh, wh, r, m, sp, n_, gap, vw,
                                                  vw_step, dt)
                        F += f
                        T += tq
                    elif gap < 2.0 * r:
                        # leaving: a contact that ended cannot have moved a radius in one step
                        self.wall_xi[i, slot] = zero
        if ti.static(self.has_coils or self.has_meshes):   # spheres only (Model.validate)
            f, tq = self.canister_wall_forces(i, x, v, w, vh, wh, r, m, sp, t, dt)
            F += f
            T += tq
        return F, T

    @ti.func
    def advance_particle(self, i, nb: ti.template(), c, b, dt, off, wall_vel, ksteps: ti.template(), t):
        """Forces on particle i from buffer b, integrated into buffer 1 - b; t: the step's start time (s, f64)."""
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
                    # the pairs i owns were summed by the pair pass; gather those owned by lower neighbours
                    F += nb.own_force[i]
                    T += nb.own_torque[i]
                    kmax = h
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
                        F += f
                        if ti.static(self.own_sums):       # only lower owners here: body 2's torque
                            T += ti.Vector([res[3], res[4], res[5]])
                        else:                              # the common application point
                            T += self.min_image(ti.Vector([res[3], res[4], res[5]]) - x).cross(f)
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

    def step(self, n: int = 1):
        """Advance ``n`` steps (CPU: up to ``max_steps_per_launch`` per kernel launch, else
        ``steps_per_launch``). Raises FloatingPointError on a non-finite value, naming the first
        offending particle."""
        if self.persistent:
            self._step_persistent(n)
            return
        done = 0
        while done < n:
            # up to launch_batch launches queued without a read back (a device sync on a GPU); those
            # after the one that raises the flag do nothing, and steps_run says how many steps ran
            b, s0 = self.state.buffer, self.step_count
            self.steps_run[None] = 0
            queued = 0
            for _ in range(self.launch_batch):
                if queued >= n - done:
                    break
                k = self.steps_per_launch if n - done - queued >= self.steps_per_launch else 1
                self._advance(self.nb, self.nb_cur, (b + queued) % 2, self.dt, s0 + queued, self.dt,
                              self.time_origin, k)
                queued += k
            ran = int(self.steps_run[None])
            self.state.buffer = (b + ran) % 2
            self.step_count += ran
            self.time = self.step_count * self.dt + self.time_origin
            done += ran
            flag = self.flag[None]
            if flag:
                if flag >= 2:
                    raise FloatingPointError(self._nonfinite_message())
                self.rebuild()

    def _step_persistent(self, n: int):
        done = 0
        while done < n:
            m = min(n - done, self.max_steps_per_launch)
            b = self.state.buffer
            s, c, stop, rebuilt = (int(v) for v in self._run_steps(self.nb, self.nb_cur, b, self.dt, self.step_count,
                                                                    self.dt, self.time_origin, m, 0))
            self.state.buffer = b ^ (s & 1)
            self.nb_cur = c
            self.rebuilds += rebuilt
            self.step_count += s
            self.time = self.step_count * self.dt + self.time_origin
            done += s
            if stop == 5:
                raise WorkersStalled(stalled_message(self.workers, self.barrier_spins, self.step_count))
            if stop == 2:
                raise FloatingPointError(self._nonfinite_message())
            if stop == 3:          # the lists outgrew the store: the host rebuild grows it
                self.rebuild()
            elif stop == 4:
                raise CapacityError("one-sided neighbour entries after a rebuild "
                                    "(internal error: the pair criterion must be symmetric)")
