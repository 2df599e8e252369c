"""Run a scene's model for a number of steps on one Taichi backend and save its state, for the
tests that compare backends (tests/test_vulkan.py). A separate process per backend: Taichi runs one
backend per process.

    python tests/backend_run.py ARCH SCENE PRESET STEPS OUT.npz [--set K=V ...] [--seed S]
        [--checkpoint-out CK.h5 --checkpoint-at K] [--checkpoint-in CK.h5]

STEPS counts from the start of the run: --checkpoint-out writes a checkpoint at step K;
--checkpoint-in restores one (written on any backend) and steps on from its step. OUT.npz holds the final ``Simulation.read()`` arrays, ``step_count``,
``time``, ``rebuilds`` and the count of wrong reverse links in the neighbour lists.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("arch")
    ap.add_argument("scene")
    ap.add_argument("preset")
    ap.add_argument("steps", type=int)
    ap.add_argument("out")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--checkpoint-out")
    ap.add_argument("--checkpoint-at", type=int, default=0)
    ap.add_argument("--checkpoint-in")
    a = ap.parse_args(argv)

    import h5py

    from taichi_dem import scenes
    from taichi_dem.engine import runtime
    from taichi_dem.io.checkpoint import restore_checkpoint, save_checkpoint

    runtime.init(arch=a.arch)
    from taichi_dem.engine.simulation import Simulation

    sc = scenes.get(a.scene)
    over = {k: json.loads(v) for k, v in (s.split("=", 1) for s in a.set)}
    values = sc.resolve(a.preset, over)
    sim = Simulation(sc.build(values, np.random.default_rng(a.seed)))
    if a.checkpoint_in:
        with h5py.File(a.checkpoint_in, "r") as f:
            restore_checkpoint(sim, f["checkpoint"])
    if a.checkpoint_out:
        sim.step(a.checkpoint_at - sim.step_count)
        with h5py.File(a.checkpoint_out, "w") as f:
            save_checkpoint(sim, f.create_group("checkpoint"))
    sim.step(a.steps - sim.step_count)
    state = sim.read()
    # the reverse links of the neighbour lists: slot rev[i, a] of owner j = idx[i, a] holds i
    c = sim.nb_cur
    idx, cnt, own, rev = (getattr(sim.nb, k).to_numpy()[c] for k in ("idx", "count", "own_start", "rev"))
    state["bad_reverse_links"] = sum(int(rev[i, a] < 0 or idx[idx[i, a], rev[i, a]] != i)
                                     for i in range(sim.n) for a in range(own[i]))
    state["reverse_links"] = int(own.sum())
    state.update(step_count=sim.step_count, time=sim.time, rebuilds=sim.rebuilds, serial=sim.serial,
                 persistent=sim.persistent)
    np.savez(a.out, **state)
    return 0


if __name__ == "__main__":
    sys.exit(main())
