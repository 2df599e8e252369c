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
    for each particle i (parallel), motion pass (motion.py):
        F = m g + own share, T = own torque; + the pairs owned by lower neighbours, summed from zero in
            their order: gathered from their slots, or (CPU, a j whose owners are all in one worker's
            run of the pair pass) added up by the pair pass itself (persistent.py plan_direct_sums)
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

from . import motion, runtime
from .canister_walls import CanisterWallsMixin
from .cells import CellGrid, NeighbourStore
from .container import ContainerMixin
from .diagnostics import DiagnosticsMixin, RunawayError  # noqa: F401  (re-exported)
from .geometry import PARALLEL_SIN2
from .model import Model
from .motion import MotionPassMixin
from .neighbours import CapacityError, NeighbourListsMixin  # noqa: F401  (re-exported)
from .pairs import PairContactsMixin
from .phases import PhaseTimingMixin
from .persistent import PersistentStepMixin, barrier_spins, persistent_wanted
from .readout import ReadoutMixin
from .state import State


@ti.data_oriented
class Simulation(PairContactsMixin, MotionPassMixin, NeighbourListsMixin, PersistentStepMixin, ContainerMixin,
                 CanisterWallsMixin, DiagnosticsMixin, ReadoutMixin, PhaseTimingMixin):
    """A :class:`Model` on Taichi fields. Call :func:`taichi_dem.engine.runtime.init` first."""

    # fields rewritten before they are read (the step kernels' counters and flags): not in checkpoints
    SCRATCH = ("halt", "pair_range", "probe_fail", "run_info", "stalled", "steps_run", "sums_here", "sync",
               "wall_slack", "work", *ReadoutMixin.READOUT_FIELDS)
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
        # persistent kernel: each worker's pair pass takes one run of particles in increasing order and
        # adds body 2's force to its sums directly where all of body 2's owners are in that run (no result
        # slot, no gather: engine/pairs.py, persistent.py plan_direct_sums; ``direct_sums``); the runs
        # are replanned at every launch and rebuild
        self.pair_range = ti.field(ti.i32, shape=self.workers + 1)   # worker w's run: [pair_range[w], [w + 1])
        self.sums_here = ti.field(ti.i32, shape=self.n)    # 1: all of i's lower owners are in i's run
        self.work = ti.field(ti.i64, shape=(2, self.n_segments))   # its block counters, per phase parity
        self.time_origin = 0.0
        self.clamp_normal = bool(model.contact.clamp_normal)
        self.n_ends = 2 if self.has_rods else 1
        self.share_wall_mass = bool(model.contact.share_wall_mass) and self.n_ends == 2
        self.n_walls = len(self.planes) + (1 if self.has_cylinder else 0)
        self.n_wall_slots = self.n_walls * self.n_ends
        self.setup_canister_walls(model)     # coils, meshes, sinks (container.py): more wall slots
        self.gravity = tuple(map(float, model.gravity))
        self.parallel_sin2 = PARALLEL_SIN2[self.precision]
        self.kt_over_kn = float(model.contact.kt_over_kn)
        self.ct_over_cn = float(model.contact.ct_over_cn)
        self.rolling_mu = float(model.contact.rolling_friction)      # compile-time: 0 compiles none of it
        self.wall_rolling_mu = model.contact.wall_rolling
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
        # a particle farther than 2 r from every plane and the cylinder skips them until it and the
        # container may have moved that far (motion.py add_wall_forces); not where a periodic wrap moves
        # a particle across the domain along a plane's normal. <= 0: look at them in the next step (the
        # rebuild at the end of __init__ sets every slack so)
        periodic_axes = [k for k in range(2) if self.periodic[k] is not None]
        wraps_across = (bool(periodic_axes) and self.has_cylinder) or any(
            p[1][k] != 0.0 for p in self.planes for k in periodic_axes)
        self.wall_skip = motion.WALL_SKIP and self.n_walls > 0 and not wraps_across
        self.wall_scale = max([abs(c) for p in self.planes for c in p[0]]
                              + ([abs(self.cyl[0]) + abs(self.cyl[1]) + self.cyl[2]] if self.cyl else []) + [0.0])
        self.wall_slack = ti.field(self.real, shape=self.n if self.wall_skip else 1)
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

    def forget_wall_gaps(self):
        """Every particle looks at the planes and the cylinder in its next step (the walls' skip,
        motion.py): after the host wrote the state (a restore, and every rebuild the host asks for:
        :meth:`rebuild`)."""
        self.wall_slack.fill(-1)

    @property
    def direct_sums(self) -> bool:
        """The persistent kernel sums body 2's share in the pair pass where it can (it needs the owner's
        own share summed there too)."""
        return self.own_sums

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
            travel = self.container_travel(off, self.time_at(step0 + sub + 1, dt64, t0))
            ti.loop_config(serialize=ti.static(self.serial))
            for i in range(self.n):
                if self.halt[None] == 0:
                    self.pair_pass(i, nb, c, bb, dt, False)
            ti.loop_config(serialize=ti.static(self.serial))
            for i in range(self.n):
                if self.halt[None] == 0:
                    self.advance_particle(i, nb, c, bb, dt, off, wall_vel, travel, ksteps, t, False)
        if self.halt[None] == 0:
            self.steps_run[None] += ksteps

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
            self.steps_done(b, ran)
            done += ran
            self.rebuild_if_flagged()

    def steps_done(self, b: int, ran: int):
        """The host's clock after ``ran`` steps from buffer b (the launch path's and the profile's)."""
        self.state.buffer = (b + ran) % 2
        self.step_count += ran
        self.time = self.step_count * self.dt + self.time_origin

    def rebuild_if_flagged(self):
        """After launch-path steps: stop on a non-finite value, or rebuild the lists when asked."""
        flag = self.flag[None]
        if flag:
            if flag >= 2:
                raise FloatingPointError(self._nonfinite_message())
            self.rebuild(moved=False)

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
                raise self.stalled_error()
            if stop == 2:
                raise FloatingPointError(self._nonfinite_message())
            if stop == 3:          # the lists outgrew the store: the host rebuild grows it
                self.rebuild(moved=False)
            elif stop == 4:
                raise CapacityError("one-sided neighbour entries after a rebuild "
                                    "(internal error: the pair criterion must be symmetric)")
