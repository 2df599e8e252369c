"""``taichi-dem view --live SCENE``: a simulation stepped as the window draws it.

:class:`LiveSimulation` is the window's source (:func:`taichi_dem.render.viewer.run_window`): each
advance steps ``every`` simulated seconds; ``w`` writes the current state as a frame, with a series
row and a checkpoint, into a run file (opened at the first ``w``), which ``taichi-dem render``,
``view`` and ``taichi_dem.open_run`` read like any run's.
"""
from __future__ import annotations

import os

from ..render.framing import offset_container
from .api import Simulation


class LiveSimulation:
    def __init__(self, sim: Simulation, every: float, out: str, overwrite: bool = False):
        self.sim, self.every, self.out, self.overwrite = sim, float(every), out, overwrite
        self.name = f"live-{sim.scene.name}"
        self.recording = False

    def frame(self) -> dict:
        s = self.sim.state()
        off = self.sim.engine.container_motion(self.sim.time)[0]
        s["container"] = offset_container(self.sim.model.container, off)
        return s

    def advance(self):
        self.sim.run(self.every)

    def label(self) -> str:
        return f"live {self.sim.scene.name}, step {self.sim.step_count}"

    def write(self) -> str:
        if not self.recording:
            self.sim.record(self.out, overwrite=self.overwrite)
            self.recording = True
        k = self.sim.write_frame()
        return f"wrote frame {k - 1} (t = {self.sim.time:.4f} s) and a checkpoint to {os.path.basename(self.out)}"

    def close(self):
        self.sim.close()
