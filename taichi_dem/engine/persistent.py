"""Many steps per kernel launch on the CPU: one worker per pool thread, spin barriers between phases.

Why. Taichi 1.7.4 runs a CPU parallel loop as one static chunk per pool thread and wakes the pool
for every loop. Measured on the 2-core CI-like machine: 0.1-1 ms per parallel loop (thread wake-up
in the VM), against ~1 ms of work per step for the 11 232-sphere ``bed``; a step has two loops and a
rebuild five. So on the CPU ``Simulation.step(n)`` launches :meth:`_run_steps` once per (up to)
``max_steps_per_launch`` steps: the outer loop has one iteration that works per pool thread (the
first of each thread's chunk of ``CHUNK`` iterations), the workers share out blocks of
``BLOCK`` particles (two workers from the two ends of one contiguous segment, :meth:`grab`), and
the phases of a step (pair pass, motion pass) and of a neighbour rebuild (wrap and bin, prefix sum
by worker 0, scatter, lists, reverse slots) are separated by a barrier on an atomic counter. The rebuild runs inside the launch when the skin criterion trips; the launch
returns to the host only when the lists outgrow their capacity (the host grows the store), a value
is non-finite, or the steps are done.

The pair pass is cut differently: each worker takes one run of particles, in increasing order, cut
at every launch and rebuild so that the runs hold about the same number of pairs
(:meth:`plan_direct_sums`). A pair whose body 2 has all its owners in that run adds its force on
body 2 to body 2's sum (``low_force``) instead of a result slot; the motion pass reads that sum
rather than gathering the slots. The sum runs over the owners in increasing order from zero, as the
gather does, so the bits do not change; one worker computes every pair this way (no slot is
written, none gathered), two on the bed leave only the particles just past the cut to the gather.

The physics is the same code as the launch path (``pair_pass``, ``advance_particle``,
``build_list_of``, ...), so both paths give the same trajectory bit for bit when they rebuild at the
same steps (tested). A probe at set-up checks that the pool really runs the workers at the same
time (else a barrier would wait forever); if not, or with ``TAICHI_DEM_PERSISTENT=0``, or on a GPU
(no grid-wide barrier), the launch path is used.

Cost of the design: a waiting worker spins, so a machine oversubscribed with other work slows it
more than the launch path (use ``--threads 1`` there: one worker, no barriers, no pool at all); for
the same reason there are never more workers than cores, whatever ``--threads`` asks.
"""

import os

import taichi as ti

from .errors import WorkersStalled

CHUNK = 512    # iterations per pool thread of the outer loop: Taichi's smallest static chunk
BLOCK = 64     # particles per work block (see PersistentStepMixin.grab)
PROBE_SPINS = 200_000_000   # a worker waits this long (~0.5 s) for the others in the set-up probe
# a worker waits this many spins (about 10-60 s) at a barrier for the others before it gives up and the
# launch stops with WorkersStalled: a pool thread that never comes (descheduled for good) fails loudly
BARRIER_SPINS = 4_000_000_000


def stalled_message(workers: int, spins: int, step: int) -> str:
    return (f"the {workers} step workers did not all reach a barrier within {spins:.3g} spins at step {step} "
            "(a pool thread that does not run: a machine oversubscribed with other work?); the state is no "
            "longer consistent: rerun from the last checkpoint with --threads 1, or TAICHI_DEM_PERSISTENT=0 "
            "(one kernel launch per step, no barriers)")


def barrier_spins() -> int:
    """The barrier's spin limit: ``TAICHI_DEM_BARRIER_SPINS`` or :data:`BARRIER_SPINS`."""
    try:
        return max(1, int(os.environ.get("TAICHI_DEM_BARRIER_SPINS", BARRIER_SPINS)))
    except ValueError:
        return BARRIER_SPINS


def persistent_wanted(arch_is_cpu: bool, requested: bool | None) -> bool:
    """The persistent path unless asked otherwise (argument, then ``TAICHI_DEM_PERSISTENT=0``)."""
    if not arch_is_cpu:
        return False
    if requested is not None:
        return bool(requested)
    return os.environ.get("TAICHI_DEM_PERSISTENT", "1") != "0"


class PersistentStepMixin:
    """Needs from the Simulation: ``n``, ``workers``, ``n_segments``, the fields ``sync``, ``work``,
    ``run_info``, ``probe_fail`` and ``flag``, the step funcs (``pair_pass``, ``advance_particle``,
    ``container_phase``, ``time_at``) and the list-building funcs of neighbours.py and cells.py."""

    @ti.func
    def barrier(self, w, nbar):
        """Wait until every worker has reached barrier number nbar + 1; returns nbar + 1. Worker 0 then
        zeroes the block counters of the phase after next (their last users have all arrived here).
        A worker that has waited ``barrier_spins`` spins marks the launch stalled, and every waiting
        worker leaves once it is marked; from then on :meth:`grab` hands out no block, so no phase
        runs on unfinished inputs, and :meth:`_run_steps` stops with code 5."""
        nbar += 1
        if ti.static(self.workers > 1):
            ti.atomic_add(self.sync[None], 1)
            target = nbar * ti.static(self.workers)
            k = ti.i64(0)
            while ti.atomic_or(self.sync[None], 0) < target:
                k += 1
                if k >= ti.i64(ti.static(self.barrier_spins)):
                    ti.atomic_or(self.stalled[None], 1)
                if ti.atomic_or(self.stalled[None], 0) != 0:
                    break
        if w == 0:
            for g in ti.static(range(self.n_segments)):
                self.work[(nbar + 1) % 2, g] = 0
        return nbar

    @ti.func
    def grab(self, w, nbar):
        """The next block of particles for worker w in the phase after barrier nbar, or ``nblk`` when
        none is left. The blocks are cut into one contiguous segment per pair of workers; the even
        worker takes its segment's blocks from the front, the odd one from the back, until they
        meet (one atomic add on a counter holding both counts): each keeps mostly the same
        particles from phase to phase and step to step (they stay in its core's cache), and neither
        waits long for the other. Which worker computes a particle never changes its result."""
        nblk = ti.static((self.n + BLOCK - 1) // BLOCK)
        g = w // 2
        lo = g * nblk // ti.static(self.n_segments)
        size = (g + 1) * nblk // ti.static(self.n_segments) - lo
        blk = nblk
        back = w % 2
        old = ti.atomic_add(self.work[nbar % 2, g], ti.i64(1) << ti.i64(32 * back))
        taken_front = ti.cast(old & ti.i64(0xFFFFFFFF), ti.i32)
        taken_back = ti.cast(old >> ti.i64(32), ti.i32)
        if taken_front + taken_back < size:
            if back:
                blk = lo + size - 1 - taken_back
            else:
                blk = lo + taken_front
        if ti.static(self.workers > 1):
            # a launch marked stalled (:meth:`barrier`) hands out no more work: a worker that left a
            # barrier early must not start a phase whose inputs the others have not finished
            if ti.atomic_or(self.stalled[None], 0) != 0:
                blk = nblk
        return blk

    @ti.kernel
    def _probe_workers(self, spins: ti.i32) -> ti.i32:
        """Workers that gave up waiting for the others (0: they run concurrently)."""
        self.sync[None] = 0
        self.probe_fail[None] = 0
        ti.loop_config(serialize=ti.static(self.workers == 1))
        for ww in range(ti.static(self.workers * CHUNK)):
            if ww % CHUNK == 0:
                ti.atomic_add(self.sync[None], 1)
                k = 0
                while ti.atomic_or(self.sync[None], 0) < ti.static(self.workers) and k < spins:
                    k += 1
                if k >= spins:
                    ti.atomic_add(self.probe_fail[None], 1)
        return self.probe_fail[None]

    def stalled_error(self) -> WorkersStalled:
        """What a launch that stopped with code 5 raises (:meth:`barrier`)."""
        return WorkersStalled(stalled_message(self.workers, self.barrier_spins, self.step_count))

    def workers_run_together(self) -> bool:
        return self.workers == 1 or self._probe_workers(PROBE_SPINS) == 0

    @ti.kernel
    def _run_steps(self, nb: ti.template(), c: ti.i32, b: ti.i32, dt: float, step0: ti.i64, dt64: ti.f64,
                   t0: ti.f64, max_steps: ti.i32, rebuild_first: ti.i32) -> ti.math.ivec4:
        """Up to ``max_steps`` steps from buffer b and list copy c, rebuilding the lists inside (and
        before the first step if ``rebuild_first``). Returns (steps done, list copy in use, stop
        code, rebuilds): stop 0 done, 2 non-finite value, 3 lists over capacity (that rebuild not
        done: the host grows the store), 4 one-sided entries, 5 the workers stalled at a barrier (the
        state is then inconsistent)."""
        self.sync[None] = 0
        self.stalled[None] = 0
        for g in ti.static(range(self.n_segments)):
            self.work[0, g] = 0
            self.work[1, g] = 0
        nblk = ti.static((self.n + BLOCK - 1) // BLOCK)
        ti.loop_config(serialize=ti.static(self.workers == 1))
        for ww in range(ti.static(self.workers * CHUNK)):
            if ww % CHUNK == 0:
                w = ww // CHUNK
                cc = c
                bb = b
                s = 0
                stop = 0
                rebuilt = 0
                nbar = 0
                need = rebuild_first
                if ti.static(self.direct_sums):
                    nbar = self.plan_direct_sums(w, nb, cc, nbar)
                while stop == 0 and (s < max_steps or need):
                    if need:
                        # after a step: every worker has read the flag before worker 0 clears it
                        nbar = self.barrier(w, nbar)
                        stop, nbar = self.rebuild_in_launch(w, nb, cc, bb, nbar)
                        if stop == 0:
                            cc = 1 - cc
                            rebuilt += 1
                            if ti.static(self.direct_sums):
                                nbar = self.plan_direct_sums(w, nb, cc, nbar)
                        need = 0
                    else:
                        ts = self.time_at(step0 + s, dt64, t0)
                        off, wall_vel = self.container_phase(ts)
                        travel = self.container_travel(off, self.time_at(step0 + s + 1, dt64, t0))
                        if ti.static(self.direct_sums):
                            # a launch marked stalled starts no phase (as :meth:`grab` hands out no block)
                            if ti.atomic_or(self.stalled[None], 0) == 0:
                                for i in range(self.pair_range[w], self.pair_range[w + 1]):
                                    self.pair_pass(i, nb, cc, bb, dt, True)
                        else:
                            blk = self.grab(w, nbar)
                            while blk < nblk:
                                for i in range(blk * BLOCK, ti.min(self.n, blk * BLOCK + BLOCK)):
                                    self.pair_pass(i, nb, cc, bb, dt, False)
                                blk = self.grab(w, nbar)
                        nbar = self.barrier(w, nbar)
                        blk = self.grab(w, nbar)
                        while blk < nblk:
                            for i in range(blk * BLOCK, ti.min(self.n, blk * BLOCK + BLOCK)):
                                self.advance_particle(i, nb, cc, bb, dt, off, wall_vel, travel, 1, ts,
                                                      ti.static(self.direct_sums))
                            blk = self.grab(w, nbar)
                        nbar = self.barrier(w, nbar)
                        s += 1
                        bb = 1 - bb
                        fl = self.flag[None]
                        if fl >= 2:
                            stop = 2
                        elif fl == 1:
                            need = 1
                    if ti.atomic_or(self.stalled[None], 0) != 0:
                        stop = 5
                        need = 0
                if w == 0:
                    self.run_info[0] = s
                    self.run_info[1] = cc
                    self.run_info[2] = stop
                    self.run_info[3] = rebuilt
        return ti.math.ivec4(self.run_info[0], self.run_info[1], self.run_info[2], self.run_info[3])

    @ti.func
    def plan_direct_sums(self, w, nb: ti.template(), c, nbar):
        """Worker 0 cuts the particles into one run per worker for the pair pass, of about equal work
        (owned pairs + 1 each, list copy c), and marks in ``sums_here`` the particles whose lower
        neighbours all lie in their own run: their owners are taken by one worker in increasing order,
        so the pair pass sums their share directly (:meth:`pair_pass`, ``direct``) in the order the
        gather would (the same value to the bit); the others' share goes through the result slots and the
        gather. Returns nbar after the barrier that publishes the plan."""
        if w == 0:
            total = ti.i64(0)      # pairs + particles, times the workers: past 2^31 for large beds
            for i in range(self.n):
                total += nb.count[c, i] - nb.own_start[c, i] + 1
            r = 0
            start = 0
            done = ti.i64(0)
            self.pair_range[0] = 0
            for i in range(self.n):
                while r < ti.static(self.workers - 1) and done * ti.static(self.workers) >= (r + 1) * total:
                    r += 1
                    start = i
                    self.pair_range[r] = i
                lowest = i
                if nb.own_start[c, i] > 0:
                    lowest = nb.idx[c, i, 0]
                self.sums_here[i] = 1 if lowest >= start else 0
                done += nb.count[c, i] - nb.own_start[c, i] + 1
            while r < ti.static(self.workers - 1):
                r += 1
                self.pair_range[r] = self.n
            self.pair_range[ti.static(self.workers)] = self.n
        return self.barrier(w, nbar)

    @ti.func
    def rebuild_in_launch(self, w, nb: ti.template(), c, b, nbar):
        """:meth:`_build_lists` (copy c -> 1 - c, buffer b) by the workers; returns (stop, nbar)."""
        nblk = ti.static((self.n + BLOCK - 1) // BLOCK)
        if w == 0:
            self.flag[None] = 0
            nb.max_count[None] = 0
            nb.missing[None] = 0
        blk = self.grab(w, nbar)
        while blk < nblk:
            for i in range(blk * BLOCK, ti.min(self.n, blk * BLOCK + BLOCK)):
                if ti.static(self.periodic != (None, None)):
                    self.wrap_position(i, b)
                self.grid.bin_particle(self.state.pos, b, i)
            blk = self.grab(w, nbar)
        nbar = self.barrier(w, nbar)
        if w == 0:
            self.grid.prefix_cells()
        nbar = self.barrier(w, nbar)
        blk = self.grab(w, nbar)
        while blk < nblk:
            for i in range(blk * BLOCK, ti.min(self.n, blk * BLOCK + BLOCK)):
                self.grid.place_particle(i)
            blk = self.grab(w, nbar)
        nbar = self.barrier(w, nbar)
        blk = self.grab(w, nbar)
        while blk < nblk:
            for i in range(blk * BLOCK, ti.min(self.n, blk * BLOCK + BLOCK)):
                self.build_list_of(i, nb, nb, c, 1 - c, b)
            blk = self.grab(w, nbar)
        nbar = self.barrier(w, nbar)
        stop = 0
        if nb.max_count[None] > nb.capacity:
            stop = 3
        else:
            blk = self.grab(w, nbar)
            while blk < nblk:
                for i in range(blk * BLOCK, ti.min(self.n, blk * BLOCK + BLOCK)):
                    self.link_reverse_of(i, nb, 1 - c)
                blk = self.grab(w, nbar)
            nbar = self.barrier(w, nbar)
            if nb.missing[None] > 0:
                stop = 4
        return stop, nbar
