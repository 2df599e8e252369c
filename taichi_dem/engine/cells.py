"""Cell list by counting sort, and Verlet neighbour lists that carry contact history.

The grid is built with count -> prefix sum -> scatter into a compact id array (O(N)).
From it each particle gathers a *full* list of neighbours (both i->j and j->i) whose
bounding spheres come within ``skin``; lists are sorted by neighbour index so that the
order of force summation, hence the result, does not depend on the thread count.
The tangential spring of a contact lives in the list slot and is carried over at each
rebuild. Lists hold ``capacity`` neighbours; the true count is kept so the host can see
an overflow and grow the store (never a silently dropped neighbour).
"""

import math

import numpy as np
import taichi as ti


@ti.data_oriented
class NeighbourStore:
    """Full, sorted neighbour lists ``idx[c, i, k]`` (both i->j and j->i), in two copies ``c``: a
    rebuild reads copy c and writes 1 - c. Entries ``k >= own_start[c, i]`` have j > i: the pairs
    that particle i *owns* (it computes them, body 1 = i) and whose tangential spring lives in
    ``xi[c, i, k]``. For k < own_start, j < i owns the pair, at slot ``rev[c, i, k]`` of j's list.
    The pair results of a step live in ``result[i, k]`` at the owner's slot: force on body 2, then
    either body 2's torque (when the owner's own share is summed in the pair pass) or the common
    application point (when every particle gathers all its pairs), then the evaluated flag. On the
    CPU's persistent path a pair whose body 2 has all its owners in one worker's run skips the slot:
    its force and torque on body 2 go into ``low_force`` and ``low_torque`` (persistent.py).
    """

    # written by each step's pair pass before use; low_* are zero after every whole step (cleared on restore)
    SCRATCH = ("result", "own_force", "own_torque", "low_force", "low_torque")

    def __init__(self, n: int, capacity: int, real):
        self.n = n
        self.capacity = capacity
        self.idx = ti.field(ti.i32, shape=(2, n, capacity))
        self.rev = ti.field(ti.i32, shape=(2, n, capacity))
        self.xi = ti.Vector.field(3, real, shape=(2, n, capacity))   # tangential spring (m)
        self.count = ti.field(ti.i32, shape=(2, n))                  # min(true count, capacity)
        self.own_start = ti.field(ti.i32, shape=(2, n))
        # per owned slot, one block: force on body 2 (N, the larger index), body 2's torque about its
        # centre (N m) or the common application point (m), and a flag: > -1 when the pair was
        # evaluated this step (force then valid, maybe zero); padded to 8 so that no block straddles
        # two cache lines (f32)
        self.result = ti.Vector.field(8, real, shape=(n, capacity))
        self.own_force = ti.Vector.field(3, real, shape=n)           # N, sum over i's owned pairs, on i
        self.own_torque = ti.Vector.field(3, real, shape=n)          # N m, about i's centre
        # N, N m: the persistent path's pair pass adds each pair's force and torque on body 2 here where
        # all of body 2's owners are in one worker's run (its sum over its lower owners); the motion pass
        # reads and zeroes them, so they are zero between steps
        self.low_force = ti.Vector.field(3, real, shape=n)
        self.low_torque = ti.Vector.field(3, real, shape=n)
        self.max_count = ti.field(ti.i32, shape=())                  # largest true count of the last build
        self.missing = ti.field(ti.i32, shape=())                    # asymmetric entries (must be 0)
        self.xi.fill(0)
        self.count.fill(0)
        self.own_start.fill(0)

    def clear_sums(self):
        """Zero the lower owners' sums (zero between steps; a restored state may not have them so)."""
        self.low_force.fill(0)
        self.low_torque.fill(0)

    def copy_lists_from(self, other: "NeighbourStore"):
        """Counts, lists, reverse slots and springs of a smaller store (both copies)."""
        k = other.capacity
        for name in ("idx", "rev", "xi"):
            a = getattr(self, name).to_numpy()
            a[:, :, :k] = getattr(other, name).to_numpy()
            getattr(self, name).from_numpy(a)
        for name in ("count", "own_start"):
            getattr(self, name).from_numpy(getattr(other, name).to_numpy())

    def pairs(self, c: int) -> set:
        """Unordered pairs (i, j), i < j, in copy c of the lists (NumPy, for tests)."""
        idx, cnt = self.idx.to_numpy()[c], self.count.to_numpy()[c]
        return {(min(i, int(j)), max(i, int(j))) for i in range(self.n) for j in idx[i, :cnt[i]]}


@ti.data_oriented
class CellGrid:
    """Uniform grid over the domain; periodic along x and/or y when asked."""

    SCRATCH = ("cell_count", "cell_fill")   # zero between sorts (cleared again on restore)
    HOW_IT_RUNS = ("serial",)               # chosen for the backend in use, not restored (Simulation's)

    def __init__(self, n: int, lo, hi, cell_size: float, periodic=(None, None), periodic_origin=(0.0, 0.0),
                 real=ti.f32, serial: bool = False):
        self.serial = bool(serial)   # tiny systems: one thread, no thread-pool dispatch (~0.1 ms a loop)
        lo = np.array(lo, float)
        hi = np.array(hi, float)
        self.periodic = tuple(periodic)
        self.is_periodic = (periodic[0] is not None, periodic[1] is not None, False)
        dims = []
        for k in range(3):
            if k < 2 and periodic[k] is not None:
                lo[k] = periodic_origin[k]
                hi[k] = periodic_origin[k] + periodic[k]
            dims.append(max(1, int(math.floor((hi[k] - lo[k]) / cell_size))))
        self.dims = tuple(dims)
        self.lo = tuple(lo)
        self.inv_size = tuple(dims[k] / (hi[k] - lo[k]) for k in range(3))
        ncell = dims[0] * dims[1] * dims[2]
        if ncell > 50_000_000:
            raise ValueError(f"cell grid of {dims} cells is too large: shrink the domain")
        self.ncell = ncell
        self.cell_count = ti.field(ti.i32, shape=ncell)
        self.cell_start = ti.field(ti.i32, shape=ncell + 1)
        self.cell_fill = ti.field(ti.i32, shape=ncell)
        self.particle_cell = ti.field(ti.i32, shape=n)
        self.sorted_ids = ti.field(ti.i32, shape=n)
        # offsets per axis that visit each neighbouring cell exactly once
        self.offsets = []
        for k in range(3):
            per = k < 2 and periodic[k] is not None
            if per and dims[k] == 1:
                self.offsets.append((0, 1))
            elif per and dims[k] == 2:
                self.offsets.append((0, 2))
            else:
                self.offsets.append((-1, 2))
        self.stencil = tuple(o[1] - o[0] for o in self.offsets)   # cells visited per axis

    @ti.func
    def cell_coord(self, x):
        c = ti.Vector([0, 0, 0])
        for k in ti.static(range(3)):
            u = ti.floor((x[k] - self.lo[k]) * self.inv_size[k], ti.i32)
            if ti.static(self.is_periodic[k]):
                u = u % self.dims[k]
            else:
                u = ti.min(ti.max(u, 0), self.dims[k] - 1)
            c[k] = u
        return c

    @ti.func
    def cell_index(self, c):
        return (c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2]

    def clear_counters(self):
        """Zero the per-cell counters (the sort leaves them at zero; a restored state may not)."""
        self.cell_count.fill(0)
        self.cell_fill.fill(0)

    @ti.func
    def bin_particle(self, pos: ti.template(), b, i):
        """Sort step 1 for particle i: its cell, counted."""
        c = self.cell_index(self.cell_coord(pos[b, i]))
        self.particle_cell[i] = c
        ti.atomic_add(self.cell_count[c], 1)

    @ti.func
    def prefix_cells(self):
        """Sort step 2, serial (a while loop is never parallelised): cell starts from the counts; the
        counters are cleared as they are read, so they are zero for the next sort."""
        self.cell_start[0] = 0
        c = 1
        while c <= self.ncell:
            self.cell_start[c] = self.cell_start[c - 1] + self.cell_count[c - 1]
            self.cell_count[c - 1] = 0
            self.cell_fill[c - 1] = 0
            c += 1

    @ti.func
    def place_particle(self, i):
        """Sort step 3 for particle i: its slot in the cell-ordered id array."""
        c = self.particle_cell[i]
        slot = self.cell_start[c] + ti.atomic_add(self.cell_fill[c], 1)
        self.sorted_ids[slot] = i

    @ti.func
    def count_sort(self, pos: ti.template(), b, n):
        """Counting sort of particles 0..n-1 at pos[b, i] into cells (two parallel loops and a serial
        one: call it at a kernel's top level). The counters are zero on entry (fields start at zero,
        the prefix step clears what it has read), which saves a clearing pass."""
        ti.loop_config(serialize=ti.static(self.serial))
        for i in range(n):
            self.bin_particle(pos, b, i)
        self.prefix_cells()
        ti.loop_config(serialize=ti.static(self.serial))
        for i in range(n):
            self.place_particle(i)
