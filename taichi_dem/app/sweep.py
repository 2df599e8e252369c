"""``taichi-dem sweep``: the cross product of presets, grid values and seeds of one scene, run on Dask.

Each case is one :func:`.runner.run_scene` call in a Dask worker process (never a subprocess: a
subprocess orphaned by a killed worker would keep writing the file that the retry opens). Taichi's
runtime is global to its process, so two runs cannot share a process in two threads: every worker is
a process with one thread, running one case at a time (``--threads-per-run`` Taichi CPU threads).

No work is lost: a case whose run file holds a result with the same definition (scene, preset,
configuration, seed, duration, arch, precision) is not run again; one whose file holds only
checkpoints continues from the latest (``run --resume``; scenes with their own loop, ``drive``, start
again); a case that stopped on a guard (exit 3 in ``run``) leaves ``NAME.failed.json`` and is
reported, not rerun. A worker that dies mid-case is replaced and its case rerun by Dask, which then
resumes from the checkpoint. The tables (:mod:`.sweep_tables`) are written from the results in case
order, whatever order the cases finished in.
"""
from __future__ import annotations

import json
import os
import re
import sys
import time

from ..engine.params import ParameterError, parse_set
from .sweep_case import case_state, row_of, run_case
from .sweep_plan import TABLES, parse_grid, parse_seeds, plan, table_presets

# ---- the sweep ------------------------------------------------------------------------------------------

def _fmt_s(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}h{s // 60 % 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class ProgressLine:
    """``sweep: 3/8 done, 2 running, 1 failed, 2 queued, 1m02s, ETA 0m40s`` on stderr, when it changes."""

    def __init__(self, total: int, skipped: int, stream=sys.stderr):
        self.total, self.skipped, self.stream = total, skipped, stream
        self.t0 = time.perf_counter()
        self.last = None

    def update(self, done: int, running: int, failed: int, force: bool = False):
        elapsed = time.perf_counter() - self.t0
        fresh = done - self.skipped
        left = self.total - done
        eta = f", ETA {_fmt_s(elapsed / fresh * left)}" if fresh > 0 and left else ""
        key = (done, running, failed)
        if key == self.last and not force:
            return
        self.last = key
        queued = max(self.total - done - running, 0)
        print(f"sweep: {done}/{self.total} done, {running} running, {failed} failed, {queued} queued, "
              f"{_fmt_s(elapsed)}{eta}", file=self.stream, flush=True)


def run_serial(cases: list[dict], progress: ProgressLine) -> dict:
    """Every case one after the other in this process (``--serial``: the baseline, no Dask needed)."""
    rows, failed = {}, 0
    for case in cases:
        progress.update(progress.skipped + len(rows), 1, failed)
        rows[case["name"]] = r = run_case(case)
        if r["status"] == "interrupted":    # Ctrl-C (SIGINT) or SIGTERM: the run took its checkpoint; stop
            raise KeyboardInterrupt
        failed += r["status"] != "ok"
    progress.update(progress.skipped + len(rows), 0, failed, force=True)
    return rows


def _client(scheduler, workers: int):
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout="20s"), None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, silence_logs=40)
    return Client(cluster), cluster


def run_dask(cases: list[dict], progress: ProgressLine, scheduler=None, workers: int = 1, retries: int = 2) -> dict:
    """The cases as Dask tasks, one per case (``retries`` for a task that raised; a task whose worker
    died is rerun by the scheduler up to ``distributed.scheduler.allowed-failures`` times, default 3)."""
    import uuid

    from dask.distributed import wait

    client, cluster = _client(scheduler, workers)
    try:
        link = client.dashboard_link
        try:
            import bokeh  # noqa: F401  (distributed serves its dashboard only with bokeh installed)
            dash = f"dashboard {link}"
        except ImportError:
            dash = "no dashboard (pip install bokeh)"
        print(f"sweep: {len(cases)} cases on {client.scheduler.address} "
              f"({len(client.scheduler_info()['workers'])} workers); {dash}", file=sys.stderr, flush=True)
        token = uuid.uuid4().hex[:8]
        futures = {client.submit(run_case, c, key=f"case-{c['name']}-{token}", pure=False, retries=retries): c
                   for c in cases}
        rows, failed = {}, 0
        pending = set(futures)
        while pending:
            try:
                done, pending = wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = ()
            for fut in done:
                case = futures[fut]
                try:
                    r = fut.result()
                except Exception as e:      # KilledWorker after too many deaths, or a task that raised
                    r = row_of(case, "lost", None, f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")
                rows[case["name"]] = r
                failed += r["status"] != "ok"
            running = sum(len(v) for v in client.processing().values())   # assigned: some wait on a worker
            slots = sum(client.nthreads().values())
            progress.update(progress.skipped + len(rows), min(running, slots, len(pending)), failed)
        progress.update(progress.skipped + len(rows), 0, failed, force=True)
        return rows
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# ---- the command ----------------------------------------------------------------------------------------

def _whole(v, option: str) -> int:
    if v is None or v < 1:
        raise ParameterError(f"{option} {v!r} must be a whole number >= 1")
    return int(v)


def _scene_and_presets(args, scenes):
    if args.table is not None:
        if args.table not in TABLES:
            raise ParameterError(f"--table {args.table!r}: the named sweeps are {', '.join(TABLES)}")
        t = TABLES[args.table]
        if args.scene not in (None, t["scene"]):
            raise ParameterError(f"--table {args.table} is a sweep of {t['scene']}, not {args.scene}")
        scene = scenes.get(t["scene"])
        presets = table_presets(args.table, scene)
        for p in args.preset or ():
            if p not in presets:
                raise ParameterError(f"--table {args.table} has no preset {p!r}; its presets: {', '.join(presets)}")
        return scene, list(args.preset or presets), args.seeds or t["seeds"]
    if args.scene is None:
        raise ParameterError("sweep: give a SCENE, or --table NAME (" + ", ".join(TABLES) + ")")
    scene = scenes.get(args.scene)
    presets = list(args.preset or [None])
    for p in presets:
        if p is not None and p not in scene.presets:
            raise ParameterError(f"scene {scene.name} has no preset {p!r}; presets: {', '.join(scene.presets)}")
    return scene, presets, args.seeds or "0"


def cmd_sweep(args, scenes) -> int:
    """``taichi-dem sweep``: everything checked first (ParameterError: one line, exit 2, before any
    worker starts), then the cases not finished before run, then the tables written."""
    from .sweep_tables import phase_diagram, results_table, summary_table, write_csv

    scene, presets, seeds_text = _scene_and_presets(args, scenes)
    if len(set(presets)) < len(presets):
        raise ParameterError("--preset: a preset is given twice")
    seeds = parse_seeds(seeds_text)
    grid = parse_grid(args.grid)
    sets = parse_set(args.set)
    threads = _whole(args.threads_per_run, "--threads-per-run")
    if args.scheduler is not None:
        if args.workers is not None or args.serial:
            raise ParameterError("--scheduler: the cluster's workers run the cases; give no --workers or --serial")
        if not re.fullmatch(r"[a-z]+://\S+", args.scheduler):
            raise ParameterError(f"--scheduler {args.scheduler!r}: expected an address such as tcp://HOST:8786")
    from ..engine.runtime import check_arch, cores

    check_arch(args.arch)
    workers = _whole(args.workers, "--workers") if args.workers is not None else max(cores() // threads, 1)
    retries = args.retries
    if retries < 0:
        raise ParameterError(f"--retries {retries} must be >= 0")
    if args.window is not None and not args.window[1] > args.window[0]:
        raise ParameterError(f"--window {args.window[0]:g} {args.window[1]:g}: T1 must exceed T0 (s)")
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise ParameterError(f"--out {args.out}: exists and is not a folder")
    cases = plan(scene, presets, seeds, grid, sets, args.duration, args.out, checkpoint_every=args.checkpoint_every,
                 threads=threads, arch=args.arch, precision=args.precision)
    before, to_run = {}, []
    for c in cases:
        state, info = case_state(c)
        if state == "other" and not args.overwrite:
            raise ParameterError(f"{c['path']}: {info['reason']}; give another --out, or --overwrite to replace it")
        if state == "done":
            before[c["name"]] = row_of(c, "ok", info, attempt="finished before")
        elif state == "failed":
            before[c["name"]] = row_of(c, "failed", info.get("result"), info["message"], attempt="failed before")
        else:
            to_run.append(c)
    if to_run and not args.serial:
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise ParameterError("sweep runs on Dask: pip install 'taichi-dem[sweep]' (or give --serial)") from None
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    progress = ProgressLine(len(cases), len(before))
    if before:
        print(f"sweep: {len(before)} of {len(cases)} cases finished before (not run again)", file=sys.stderr)
    ran = {}
    if to_run:
        ran = run_serial(to_run, progress) if args.serial else \
            run_dask(to_run, progress, scheduler=args.scheduler, workers=min(workers, len(to_run)), retries=retries)
    wall = time.perf_counter() - t0
    rows = {**before, **ran}
    cols, table = results_table(cases, rows)
    results = os.path.join(args.out, "results.csv")
    write_csv(results, cols, table)
    scols, summary = summary_table(cases, table, args.window)
    summary_path = os.path.join(args.out, "summary.csv")
    write_csv(summary_path, scols, summary)
    out = dict(cases=len(cases), ran=len(ran), finished_before=len(before),
               ok=sum(r["status"] == "ok" for r in rows.values()),
               failed=sum(r["status"] != "ok" for r in rows.values()), wall_time=wall, results=results,
               summary=summary_path, workers="serial" if args.serial else (args.scheduler or workers))
    if scene.name == "rods_periodic":
        png = os.path.join(args.out, "phase_diagram.png")
        try:
            if phase_diagram(cases, table, png):
                out["phase_diagram"] = png
        except ImportError:
            print("taichi-dem: note: the phase diagram needs matplotlib: pip install 'taichi-dem[plot]'",
                  file=sys.stderr)
    for name, r in rows.items():
        if r["status"] != "ok":
            print(f"taichi-dem: note: case {name} {r['status']}: {r['message']}", file=sys.stderr)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"sweep {scene.name}: {out['cases']} cases ({out['ran']} run, {out['finished_before']} finished "
              f"before), {out['ok']} ok, {out['failed']} not ok, {wall:.1f} s on {out['workers']} "
              f"{'' if args.serial or args.scheduler else 'workers '}-> {results}, {summary_path}"
              + (f", {out['phase_diagram']}" if "phase_diagram" in out else ""))
    return 0


def add_parser(sub) -> None:
    s = sub.add_parser("sweep", help="the cross product of presets, grid values and seeds of a scene, on Dask "
                       "(docs/sweeps.md): one run file per case, results.csv, summary.csv")
    s.add_argument("scene", nargs="?", default=None, help="scene name (not needed with --table)")
    s.add_argument("--table", default=None, help="a named sweep of the thesis: " + "; ".join(
        f"{k}: {v['doc']}" for k, v in TABLES.items()))
    s.add_argument("--preset", action="append", default=None, help="a preset (repeatable; default the scene's "
                   "defaults; with --table: only these of the table)")
    s.add_argument("--seeds", default=None, help="seeds: 0-4, 0,3,7 or 5 (default 0; a table's own)")
    s.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="a parameter and its values (repeatable: the cross product)")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a parameter for every case")
    s.add_argument("--duration", type=float, default=None, help="simulated time of each case in s (default the "
                   "scene's)")
    s.add_argument("--checkpoint-every", type=float, default=None, metavar="S",
                   help="simulated seconds between checkpoints (default a tenth of the duration)")
    s.add_argument("--out", required=True, metavar="DIR", help="folder of the run files and tables")
    s.add_argument("--window", nargs=2, type=float, metavar=("T0", "T1"),
                   help="summary.csv also gets every series' mean over T0 < t <= T1 (as analyze --window)")
    s.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT", help="a running Dask scheduler "
                   "(default: a LocalCluster here)")
    s.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes (default: cores / "
                   "threads-per-run)")
    s.add_argument("--threads-per-run", type=int, default=1, help="Taichi CPU threads of each run (default 1)")
    s.add_argument("--serial", action="store_true", help="no Dask: the cases one after the other in this process")
    s.add_argument("--retries", type=int, default=2, help="Dask retries of a case that raised (default 2)")
    s.add_argument("--overwrite", action="store_true", help="replace run files in DIR of another definition")
    s.add_argument("--arch", default="cpu", choices=("cpu", "cuda", "vulkan"))
    s.add_argument("--precision", default="f32", choices=("f32", "f64"))
    s.add_argument("--json", action="store_true", help="print one JSON object (counts, paths, wall time)")
