"""The plan of a sweep: its seeds and grid parsed, the named sweeps of the thesis, and every case
checked with the scene's own validation before anything runs (:func:`plan`). A case is a plain dict
that travels to a Dask worker (:mod:`.sweep_case` runs it, :mod:`.sweep` schedules it)."""
from __future__ import annotations

import itertools
import json
import math
import os
import re

from ..engine.params import ParameterError

TIMING = ("wall_time", "particle_steps_per_s")   # the result columns that differ from one sitting to the next

# named sweeps of the thesis: scene, presets, default seeds
TABLES = {
    "3.2": dict(scene="rods_periodic", presets=None, seeds="0",
                doc="Table 3.2: every (L, Gamma) of Sim. 4-11 (19 cases), for the phase diagram of Fig 3.13"),
    "3.2-3g": dict(scene="rods_periodic", presets=("Sim4_3g", "Sim11_3g"), seeds="0-4",
                   doc="the two 3 g targets (long rods L 23 mm, short rods L 11.5 mm) over five seeds"),
}


def table_presets(name: str, scene) -> list[str]:
    t = TABLES[name]
    return list(t["presets"]) if t["presets"] else [p for p in scene.presets if re.fullmatch(r"Sim\d+_[\d.]+g", p)]


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` (inclusive), ``"0,3,7"``, ``"5"``, or a mix (``"0-2,9"``); ParameterError for a reversed
    range (``5-2``), a negative seed, a repeat or anything else."""
    seeds = []
    for part in str(text).split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if not m:
            raise ParameterError(f"--seeds {text!r}: expected seeds such as 0-4, 0,3,7 or 5 (whole numbers >= 0)")
        a, b = int(m.group(1)), int(m.group(2) if m.group(2) is not None else m.group(1))
        if b < a:
            raise ParameterError(f"--seeds {text!r}: the range {a}-{b} is reversed (write {b}-{a})")
        seeds += range(a, b + 1)
    if len(set(seeds)) < len(seeds):
        raise ParameterError(f"--seeds {text!r}: a seed repeats (the same seed gives the same run)")
    return seeds


def parse_grid(items) -> dict[str, list[str]]:
    """``["key=v1,v2", ...]`` into {key: [v1, v2]}; ParameterError for a malformed item, an empty value
    list or value, or a key given twice."""
    grid = {}
    for item in items or ():
        if "=" not in item:
            raise ParameterError(f"--grid {item!r}: expected key=v1,v2,...")
        k, vals = item.split("=", 1)
        k = k.strip()
        values = [v.strip() for v in vals.split(",")]
        if not k:
            raise ParameterError(f"--grid {item!r}: empty parameter name")
        if not vals.strip() or any(not v for v in values):
            raise ParameterError(f"--grid {item!r}: empty value list (give key=v1,v2,...)")
        if k in grid:
            raise ParameterError(f"--grid {k}: given twice (put all its values in one --grid {k}=v1,v2,...)")
        if len(set(values)) < len(values):
            raise ParameterError(f"--grid {item!r}: a value repeats")
        grid[k] = values
    return grid


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._+=-]", "_", str(text))


def case_name(preset, grid_values: dict, seed: int) -> str:
    """The run file's stem: ``PRESET[-key=value...]-seedS`` (``defaults`` without a preset)."""
    parts = [preset or "defaults"] + [f"{k}={v}" for k, v in grid_values.items()] + [f"seed{seed}"]
    return _safe("-".join(parts))


def _jsonable(v):
    from ..io.checkpoint import json_default

    return json.loads(json.dumps(v, default=json_default))


def plan(scene, presets, seeds, grid: dict, sets: dict, duration, out_dir: str, *, checkpoint_every=None,
         threads: int = 1, arch: str = "cpu", precision: str = "f32") -> list[dict]:
    """Every case of the sweep (presets outermost, then the grid's values in order, seeds innermost),
    each checked with the scene's own validation (parameter ranges, the build, the model's checks) as
    ``run`` does, before anything runs: ParameterError otherwise. A case is a plain dict (it travels to
    the worker): name, path, scene, preset, seed, overrides, params (the typed values of the grid and
    --set keys), config (every resolved value), duration, checkpoint_every, threads, arch, precision."""
    import numpy as np

    overlap = sorted(set(grid) & set(sets))
    if overlap:
        raise ParameterError(f"{', '.join(overlap)}: given in both --grid and --set")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ParameterError(f"--duration {duration!r} must be a positive number of seconds")
    if checkpoint_every is not None and not (math.isfinite(checkpoint_every) and checkpoint_every > 0):
        raise ParameterError(f"--checkpoint-every {checkpoint_every!r} must be a positive number of seconds")
    cases, checked = [], {}
    keys = list(grid)
    for preset in presets:
        for combo in itertools.product(*(grid[k] for k in keys)):
            gv = dict(zip(keys, combo))
            overrides = {**sets, **gv}
            values = scene.resolve(preset, overrides)      # unknown key, bad value, missing preset
            sig = json.dumps(_jsonable(values), sort_keys=True)
            if sig not in checked:
                model = scene.build(values, np.random.default_rng(seeds[0]))
                model.validate()
                checked[sig] = model
            d = float(duration) if duration is not None else float(scene.duration(values))
            if not (math.isfinite(d) and d > 0):
                raise ParameterError(f"{scene.name} {preset or ''}: duration {d!r} s; give --duration S")
            for seed in seeds:
                name = case_name(preset, gv, seed)
                cases.append(dict(name=name, path=os.path.join(out_dir, name + ".h5"), scene=scene.name,
                                  preset=preset, seed=int(seed), overrides=overrides,
                                  params=_jsonable({k: values[k] for k in overrides}), config=_jsonable(values),
                                  duration=d, checkpoint_every=checkpoint_every, threads=threads, arch=arch,
                                  precision=precision, n_particles=int(checked[sig].particles.n),
                                  dt=float(checked[sig].dt)))
    names = [c["name"] for c in cases]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ParameterError(f"grid values that differ only in characters a file name cannot hold: {dup[0]}.h5")
    return cases
