"""Compile time of the step (speed issue): the first launch of ``taichi-dem bench --scene S`` with
Taichi's kernel cache empty (a fresh folder) and then warm (the same folder again), and the whole
process's wall time of each.

    python benchmarks/compile_time.py [--scene bed:peers rods_periodic:Sim4_3g ...] [--threads 2]

A case is ``SCENE:PRESET``. The cache folder is set with ``TI_OFFLINE_CACHE_FILE_PATH``; the user's
own cache is not touched. The first launch holds the compile (or the cache's load), the fields'
set-up on the device and one step.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time


def first_launch(scene: str, preset: str, threads: int, cache: str) -> dict:
    env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=cache)
    cmd = [sys.executable, "-m", "taichi_dem", "bench", "--scene", scene, "--preset", preset, "--steps", "10",
           "--warmup", "0", "--threads", str(threads), "--json"]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"compile_time: {scene}:{preset} failed (exit {r.returncode}): {r.stderr.strip()[-300:]}")
    out = json.loads(r.stdout)
    return dict(first_launch_s=out["compile_time"], process_s=wall, n_particles=out["n_particles"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", nargs="+", default=["bed:peers", "rods_periodic:Sim4_3g"])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    rows = []
    for case in a.scene:
        scene, _, preset = case.partition(":")
        with tempfile.TemporaryDirectory(prefix="ti-cache-") as cache:
            cold = first_launch(scene, preset or "quick", a.threads, cache)
            warm = first_launch(scene, preset or "quick", a.threads, cache)
        row = dict(case=case, n_particles=cold["n_particles"], cold_first_launch_s=cold["first_launch_s"],
                   cold_process_s=cold["process_s"], warm_first_launch_s=warm["first_launch_s"],
                   warm_process_s=warm["process_s"])
        rows.append(row)
        print(f"{case} ({row['n_particles']} particles): first launch {row['cold_first_launch_s']:.1f} s cold, "
              f"{row['warm_first_launch_s']:.1f} s warm; whole process {row['cold_process_s']:.1f} s cold, "
              f"{row['warm_process_s']:.1f} s warm", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(dict(date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), threads=a.threads, rows=rows), f,
                      indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
