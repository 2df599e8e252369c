"""Cost against size (speed issue): ``taichi-dem bench --n N`` for packed beds of about N spheres,
each in a fresh process (so that its resident memory is its own), and a log-log plot.

    python benchmarks/size_series.py [--n 1000 10000 100000 1000000] [--layers 22] [--threads 2]
                                     [--warmup 2000] [--work 2e8] [--repeats 3] [--json OUT.json]
                                     [--plot OUT.png]

Every bed is ``--layers`` deep (``bench --n N --layers L``: wider, not taller, as N grows), so that
each has landed by the same ``--warmup`` steps (22 layers: about 2 contacts a sphere after 2000
steps, against 0.3 for a cube of 1e6 spheres, 100 layers, after 300). Each size then runs
``--work / N`` timed steps (at least 200), so that every size does about the same particle-steps.
The sizes run in ``--repeats`` interleaved rounds (1e3, ..., 1e6, then again): on this shared machine
two runs of one bench differ by up to 30 %, so the plot shows each size's median and range. Per size: particle-steps/s, compile time (first
launch), resident memory growth and field bytes per particle, the neighbour store's slots, the
rebuilds. The rates are comparable only within one sitting on one machine (docs/performance.md).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np


def bench_one(n: int, layers: int, threads: int, warmup: int, work: float) -> dict:
    steps = max(200, int(work / n))
    cmd = [sys.executable, "-m", "taichi_dem", "bench", "--n", str(n), "--layers", str(layers), "--steps", str(steps),
           "--warmup", str(warmup), "--threads", str(threads), "--json"]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"size_series: bench --n {n} failed (exit {r.returncode}): {r.stderr.strip()[-400:]}")
    out = json.loads(r.stdout)
    out["process_seconds"] = time.perf_counter() - t0
    return out


def summary(rows: list) -> list:
    """Per size: the median, least and greatest rate of its repeats, and its memory."""
    out = []
    for n in sorted({r["n_particles"] for r in rows}):
        rs = [r for r in rows if r["n_particles"] == n]
        rate = sorted(r["particle_steps_per_s"] for r in rs)
        out.append(dict(n_particles=n, repeats=len(rs), rate_median=float(np.median(rate)), rate_min=rate[0],
                        rate_max=rate[-1], compile_time_max=max(r["compile_time"] for r in rs),
                        memory_bytes_per_particle=float(np.median([r["memory_bytes_per_particle"] for r in rs])),
                        field_bytes_per_particle=rs[0]["field_bytes_per_particle"],
                        mean_contacts=rs[0]["mean_contacts"], steps=rs[0]["steps"], layers=rs[0]["layers"],
                        threads=rs[0]["threads"], precision=rs[0]["precision"],
                        neighbour_capacity=rs[0]["neighbour_capacity"]))
    return out


def plot(summ: list, path: str, ref_n: int = 10_000) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = np.array([r["n_particles"] for r in summ], float)
    med = np.array([r["rate_median"] for r in summ])
    err = np.array([[m - r["rate_min"], r["rate_max"] - m] for m, r in zip(med, summ)]).T
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
    a.errorbar(n, med, yerr=err, fmt="o-", capsize=3, label=f"median, range of {summ[0]['repeats']}")
    ref = med[int(np.argmin(np.abs(np.log(n / ref_n))))]
    a.axhspan(0.7 * ref, 1.3 * ref, color="0.9", zorder=0, label="+-30 % of N = 1e4")
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_ylim(ref / 10, ref * 3)
    a.set_xlabel("spheres N")
    a.set_ylabel("particle-steps / s")
    a.set_title(f"bed {summ[0]['layers']} layers deep, {summ[0]['threads']} thread(s), {summ[0]['precision']}",
                fontsize=9)
    a.legend(fontsize=8)
    b.loglog(n, [r["memory_bytes_per_particle"] for r in summ], "o-", label="resident growth (Taichi included)")
    b.loglog(n, [r["field_bytes_per_particle"] for r in summ], "s--", label="fields")
    b.set_xlabel("spheres N")
    b.set_ylabel("bytes / particle")
    b.legend(fontsize=8)
    for ax in (a, b):
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[1000, 10_000, 100_000, 1_000_000])
    ap.add_argument("--layers", type=int, default=22)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--warmup", type=int, default=2000)
    ap.add_argument("--work", type=float, default=2e8, help="particle-steps timed per size")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None, help="write the rows here")
    ap.add_argument("--plot", default=None, help="log-log plot (PNG)")
    a = ap.parse_args(argv)
    rows = []
    for rnd in range(a.repeats):
        for n in a.n:
            r = bench_one(n, a.layers, a.threads, a.warmup, a.work)
            r["round"] = rnd
            rows.append(r)
            mem = r.get("memory_bytes_per_particle")
            print(f"round {rnd}: N = {r['n_particles']:>8}: {r['particle_steps_per_s']:.3g} particle-steps/s, "
                  f"{r['steps']} steps, compile {r['compile_time']:.1f} s, memory {mem and f'{mem:.0f}'} B/particle "
                  f"(fields {r['field_bytes_per_particle']:.0f}), slots {r['neighbour_capacity']}, "
                  f"{r['mean_contacts']:.2f} contacts, finite {r['finite']}", flush=True)
    summ = summary(rows)
    for r in summ:
        print(f"N = {r['n_particles']:>8}: median {r['rate_median']:.3g} ({r['rate_min']:.3g}-{r['rate_max']:.3g}) "
              f"particle-steps/s, {r['memory_bytes_per_particle']:.0f} B/particle", flush=True)
    if a.json:
        os.makedirs(os.path.dirname(os.path.abspath(a.json)), exist_ok=True)
        with open(a.json, "w") as f:
            json.dump(dict(date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), summary=summ, rows=rows), f,
                      indent=1)
    if a.plot:
        plot(summ, a.plot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
