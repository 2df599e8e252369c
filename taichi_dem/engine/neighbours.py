"""Verlet neighbour lists of a :class:`taichi_dem.engine.simulation.Simulation`: minimum image, the skin
criterion, the list build with history carry-over, and the rebuild (growing the store on overflow).

A mixin: the Simulation owns the fields (``state``, ``grid``, ``nb``, ``bound_r``) and the switches."""

import taichi as ti

from .cells import NeighbourStore


class CapacityError(RuntimeError):
    pass


class NeighbourListsMixin:
    @ti.func
    def min_image(self, d_in):
        d = d_in
        for k in ti.static(range(2)):
            if ti.static(self.is_periodic[k]):
                L = ti.static(self.periodic[k])
                d[k] -= L * ti.round(d[k] / L)
        return d

    @ti.func
    def pair_in_range(self, i, j, b):
        """Bounding spheres within the skin; evaluated in (lower, higher) index order so that the
        answer is the same for (i, j) and (j, i) bit for bit (fast math may reassociate sums)."""
        lo = ti.min(i, j)
        hi = ti.max(i, j)
        d = self.min_image(self.state.pos[b, hi] - self.state.pos[b, lo])
        reach = self.bound_r[lo] + self.bound_r[hi] + self.skin
        return d.dot(d) < reach * reach

    # ------------------------------------------------------------------ neighbour lists
    @ti.kernel
    def _build_lists(self, old: ti.template(), new: ti.template(), src: ti.i32, dst: ti.i32,
                     b: ti.i32) -> ti.math.ivec2:
        """One launch: wrap periodic positions, sort into cells, then the neighbour lists into copy
        ``dst`` of ``new``, springs carried from copy ``src`` of ``old``. Clears the rebuild flag.
        Returns (largest true count, one-sided entries)."""
        self.flag[None] = 0
        if ti.static(self.periodic != (None, None)):
            ti.loop_config(serialize=ti.static(self.serial))
            for i in range(self.n):
                self.wrap_position(i, b)
        self.grid.count_sort(self.state.pos, b, self.n)
        new.max_count[None] = 0
        new.missing[None] = 0
        ti.loop_config(serialize=ti.static(self.serial))
        for i in range(self.n):
            self.build_list_of(i, old, new, src, dst, b)
        ti.loop_config(serialize=ti.static(self.serial))
        for i in range(self.n):
            self.link_reverse_of(i, new, dst)
        return ti.math.ivec2(new.max_count[None], new.missing[None])

    @ti.func
    def build_list_of(self, i, old: ti.template(), new: ti.template(), src, dst, b):
        """Particle i's sorted neighbour list in copy ``dst`` of ``new`` from the cell sort (all
        particles sorted), its tangential springs carried from copy ``src`` of ``old``; the true
        count goes into ``new.max_count`` (atomic max)."""
        sx, sy, sz = ti.static(self.grid.stencil)
        ox, oy, oz = ti.static(self.grid.offsets[0][0], self.grid.offsets[1][0], self.grid.offsets[2][0])
        cnt = 0
        if self.state.alive[i]:
            c0 = self.grid.cell_coord(self.state.pos[b, i])
            for o in range(sx * sy * sz):
                c = c0 + ti.Vector([o // (sy * sz) + ox, (o // sz) % sy + oy, o % sz + oz])
                ok = True
                for k in ti.static(range(3)):
                    if ti.static(self.is_periodic[k]):
                        c[k] = c[k] % self.grid.dims[k]
                    elif c[k] < 0 or c[k] >= self.grid.dims[k]:
                        ok = False
                if ok:
                    ci = self.grid.cell_index(c)
                    for s in range(self.grid.cell_start[ci], self.grid.cell_start[ci + 1]):
                        j = self.grid.sorted_ids[s]
                        if j != i and self.state.alive[j] and self.pair_in_range(i, j, b):
                            if cnt < new.capacity:
                                new.idx[dst, i, cnt] = j
                            cnt += 1
        ti.atomic_max(new.max_count[None], cnt)
        m = ti.min(cnt, new.capacity)
        new.count[dst, i] = m
        # insertion sort by neighbour id: summation order independent of threads
        for a in range(1, m):
            v = new.idx[dst, i, a]
            q = a - 1
            while q >= 0:
                if new.idx[dst, i, q] <= v:
                    break
                new.idx[dst, i, q + 1] = new.idx[dst, i, q]
                q -= 1
            new.idx[dst, i, q + 1] = v
        h = 0
        while h < m:
            if new.idx[dst, i, h] > i:
                break
            h += 1
        new.own_start[dst, i] = h
        # carry the tangential springs of persisting owned pairs (both lists sorted)
        po = old.own_start[src, i]
        no = old.count[src, i]
        for a in range(h, m):
            j = new.idx[dst, i, a]
            while po < no:
                if old.idx[src, i, po] >= j:
                    break
                po += 1
            found = False
            if po < no:
                if old.idx[src, i, po] == j:
                    found = True
            if found:
                new.xi[dst, i, a] = old.xi[src, i, po]
            else:
                new.xi[dst, i, a] = ti.Vector([0.0, 0.0, 0.0])
        self.state.ref_pos[i] = self.state.pos[b, i]
        self.state.ref_shaft[i] = self.state.shaft[b, i]

    @ti.func
    def link_reverse_of(self, i, new: ti.template(), dst):
        """For each pair owned by a lower neighbour of i, the owner's slot (every list built); a pair
        missing on the owner's side counts into ``new.missing``. The count is summed here and added
        once, after the loop: a global atomic inside a loop of run-time length stops that loop early on
        Vulkan (Taichi 1.7.4 on Mesa's lavapipe: a rod's list linked to 3 of its lower neighbours)."""
        miss = 0
        for a in range(new.own_start[dst, i]):
            j = new.idx[dst, i, a]
            q = new.own_start[dst, j]
            cj = new.count[dst, j]
            while q < cj:
                if new.idx[dst, j, q] >= i:
                    break
                q += 1
            if q < cj and new.idx[dst, j, q] == i:
                new.rev[dst, i, a] = q
            else:
                new.rev[dst, i, a] = -1
                miss += 1
        ti.atomic_add(new.missing[None], miss)

    @ti.func
    def wrap_position(self, i, b):
        """Particle i back into the periodic cell (buffer b)."""
        x = self.state.pos[b, i]
        for k in ti.static(range(2)):
            if ti.static(self.is_periodic[k]):
                o = ti.static(self.periodic_origin[k])
                L = ti.static(self.periodic[k])
                x[k] = o + (x[k] - o) - L * ti.floor((x[k] - o) / L)
        self.state.pos[b, i] = x

    def rebuild(self, moved: bool = True):
        """Wrap periodic positions, sort into cells and rebuild the neighbour lists (growing on overflow).
        ``moved`` (the default: a rebuild the host asks for after it wrote the state): every particle
        looks at the walls in its next step (the walls' skip, motion.py); False for the rebuilds the
        steps ask for, which move nothing."""
        if moved:
            self.forget_wall_gaps()
        if self.persistent:
            self._rebuild_persistent()
            return
        b = self.state.buffer
        src, dst = self.nb_cur, 1 - self.nb_cur
        need, missing = (int(c) for c in self._build_lists(self.nb, self.nb, src, dst, b))
        if need <= self.nb.capacity and missing:
            raise CapacityError(f"{missing} one-sided neighbour entries after a rebuild "
                                "(internal error: the pair criterion must be symmetric)")
        if need > self.nb.capacity:
            bigger = self._bigger_store(need)
            self._build_lists(self.nb, bigger, src, dst, b)
            self.nb = bigger
            self.capacity_growths += 1
        self.nb_cur = dst
        self.rebuilds += 1

    def _bigger_store(self, need: int) -> NeighbourStore:
        cap = int(max(need + 4, 1.5 * self.nb.capacity))
        if cap * self.n > 2_000_000_000 // 32:
            raise CapacityError(f"neighbour lists need {need} slots per particle for {self.n} particles: "
                                "too much memory; check for particles piled in one place")
        return NeighbourStore(self.n, cap, self.real)

    def _rebuild_persistent(self):
        """:meth:`rebuild` by the workers of the persistent kernel (no other kernel compiled). On
        overflow the lists and springs are copied into a bigger store and the rebuild repeated."""
        for _ in range(8):
            s, c, stop, done = (int(v) for v in self._run_steps(self.nb, self.nb_cur, self.state.buffer, self.dt,
                                                                 self.step_count, self.dt, self.time_origin, 0, 1))
            if stop == 5:
                raise self.stalled_error()
            if stop == 4:
                raise CapacityError("one-sided neighbour entries after a rebuild "
                                    "(internal error: the pair criterion must be symmetric)")
            if stop != 3:
                self.nb_cur = c
                self.rebuilds += done
                return
            bigger = self._bigger_store(int(self.nb.max_count[None]))
            bigger.copy_lists_from(self.nb)
            self.nb = bigger
            self.capacity_growths += 1
        raise CapacityError("neighbour lists kept overflowing after 8 growths")

    # ------------------------------------------------------------------ the step
