"""Where a step's time goes (``taichi-dem bench --profile``): the launch path's two phases, each in a
kernel of its own and timed apart, plus the neighbour rebuilds and the host's share.

A mixin of :class:`taichi_dem.engine.simulation.Simulation`. The phases run the very per-particle code of
the step (:meth:`pair_pass`, then :meth:`advance_particle`), so a run stepped by :meth:`step_phases`
follows the launch path's trajectory bit for bit (``tests/test_phases.py``); only the launches differ
(two per step, and a clock read around each). The persistent kernel of :mod:`.persistent` runs the
same code without the launches: its rate is the bench's plain figure, and the difference between
the two is the launch and host overhead this breakdown shows.
"""

import taichi as ti

PHASES = ("pairs", "motion", "rebuild", "host")
REBUILD_KERNELS = ("_build_lists",)   # the launch path's rebuild (neighbours.py)


class PhaseTimingMixin:
    @ti.kernel
    def _pairs_phase(self, nb: ti.template(), c: ti.i32, b: ti.i32, dt: float):
        """The pair pass alone: every owned pair's contact force into the list's result rows."""
        ti.loop_config(serialize=ti.static(self.serial))
        for i in range(self.n):
            self.pair_pass(i, nb, c, b, dt, False)

    @ti.kernel
    def _motion_phase(self, nb: ti.template(), c: ti.i32, b: ti.i32, dt: float, step0: ti.i64, dt64: ti.f64,
                      t0: ti.f64):
        """The motion pass alone: gather the pair forces, the walls' forces, integrate one step."""
        t = self.time_at(step0, dt64, t0)
        off, wall_vel = self.container_phase(t)
        travel = self.container_travel(off, self.time_at(step0 + 1, dt64, t0))
        ti.loop_config(serialize=ti.static(self.serial))
        for i in range(self.n):
            self.advance_particle(i, nb, c, b, dt, off, wall_vel, travel, 1, t, False)

    def step_phases(self, n: int) -> None:
        """Advance ``n`` steps phase by phase (launch path only): the pair pass, the motion pass, and a
        rebuild when one is flagged, each its own launch. :func:`kernel_seconds` then says where the
        time went (Taichi's kernel profiler on)."""
        if self.persistent:
            raise RuntimeError("step_phases runs the launch path: build the Simulation with persistent=False")
        for _ in range(n):
            b = self.state.buffer
            self._pairs_phase(self.nb, self.nb_cur, b, self.dt)
            self._motion_phase(self.nb, self.nb_cur, b, self.dt, self.step_count, self.dt, self.time_origin)
            self.steps_done(b, 1)
            self.rebuild_if_flagged()


def kernel_seconds() -> dict:
    """Seconds inside kernels since the kernel profiler was last cleared (``ti.profiler``; Taichi
    started with ``kernel_profiler=True``), per phase: ``pairs``, ``motion``, ``rebuild`` (the list
    builds and their growth), ``other`` (field reads and writes from the host, and the rest)."""
    from taichi.lang import impl

    prog = impl.get_runtime().prog
    prog.sync_kernel_profiler()
    prog.update_kernel_profiler()
    out = dict(pairs=0.0, motion=0.0, rebuild=0.0, other=0.0)
    for rec in prog.get_kernel_profiler_records():
        name = rec.name
        key = ("pairs" if name.startswith("_pairs_phase") else "motion" if name.startswith("_motion_phase")
               else "rebuild" if name.startswith(REBUILD_KERNELS) else "other")
        out[key] += rec.kernel_time * 1e-3          # ms
    return out
