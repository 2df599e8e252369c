"""Runs defined in a TOML file: ``taichi-dem run --config case.toml`` and ``taichi-dem show RUN.h5 --config``.

A case file holds what the ``run`` flags say, under the flags' names (``-`` or ``_``), and the
``--set`` values in a table::

    scene = "bed"
    preset = "quick"          # optional
    duration = 0.05           # s; optional, as every key below
    frames_every = 0.005
    seed = 1
    out = "runs/bed.h5"

    [set]
    settle_time = 0.02
    restitution = 0.8

Flags given on the command line win over the file; ``--set`` items on the command line come after the
file's table (the last one for a key wins). Every run file keeps its definition (root attribute
``run_config``, JSON) and ``show RUN.h5 --config`` prints it as a case file that reruns it (no ``out``:
give one with ``--out``).
"""
from __future__ import annotations

import json
import math
import tomllib

from ..engine.params import ParameterError

# key: (accepted Python types, what the error says it must be, choices or None)
KEYS = {
    "scene": (str, "a scene name", None),
    "preset": (str, "a preset name", None),
    "duration": ((int, float), "a number of seconds", None),
    "frames_every": ((int, float), "a number of seconds", None),
    "checkpoint_every": ((int, float), "a number of seconds", None),
    "render_every": ((int, float), "a number of seconds", None),
    "out": (str, "a file name", None),
    "image": (str, "a file name", None),
    "color": (str, "a colour mode", ("species", "tag", "speed")),
    "arch": (str, "a backend", ("cpu", "cuda", "vulkan")),
    "precision": (str, "a precision", ("f32", "f64")),
    "threads": (int, "a whole number", None),
    "seed": (int, "a whole number", None),
    "overwrite": (bool, "true or false", None),
}
RERUN_KEYS = ("scene", "preset", "duration", "frames_every", "checkpoint_every", "render_every", "color", "seed",
              "arch", "precision")


def load_config(path: str) -> dict:
    """The case file as ``{key: value, "set": {...}}``, checked; ParameterError (one line) otherwise."""
    try:
        with open(path, "rb") as fh:
            raw = tomllib.load(fh)
    except FileNotFoundError:
        raise ParameterError(f"--config {path}: no such file") from None
    except OSError as e:
        raise ParameterError(f"--config {path}: cannot read ({e.strerror})") from None
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"--config {path}: not valid TOML: {e}") from None
    out = {}
    for key, v in raw.items():
        k = key.replace("-", "_")
        if k == "set":
            if not isinstance(v, dict):
                raise ParameterError(f"--config {path}: 'set' must be a table of parameter = value")
            for name, x in v.items():
                if isinstance(x, (dict, list)) or not isinstance(x, (bool, int, float, str)):
                    raise ParameterError(f"--config {path}: set.{name} must be a number, true/false or a string")
            out["set"] = dict(v)
            continue
        if k not in KEYS:
            raise ParameterError(f"--config {path}: unknown key {key!r} (known: {', '.join(KEYS)}, [set])")
        types, what, choices = KEYS[k]
        if isinstance(v, bool) and types is not bool or not isinstance(v, types):
            raise ParameterError(f"--config {path}: {key} = {_toml(v)} must be {what}")
        if choices and v not in choices:
            raise ParameterError(f"--config {path}: {key} = {_toml(v)} must be one of {', '.join(choices)}")
        out[k] = float(v) if types == (int, float) else v
    return out


def apply_config(args, cfg: dict, defaults: dict):
    """Fill ``args`` (the parsed ``run`` flags) from ``cfg`` where the flag kept its default ``defaults[k]``."""
    for k, v in cfg.items():
        if k == "set":
            args.set = [f"{name}={_plain(x)}" for name, x in v.items()] + list(args.set)
        elif getattr(args, k) == defaults.get(k):
            setattr(args, k, v)


def _plain(x) -> str:
    """A TOML value as ``--set`` text that :meth:`Param.check` reads back the same."""
    if isinstance(x, bool):
        return "true" if x else "false"
    return repr(x) if isinstance(x, float) else str(x)


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    return json.dumps(str(v))      # a TOML basic string (JSON escapes are TOML's)


def dump_config(cfg: dict, comment: str = "") -> str:
    """TOML text of a run definition (``run_config``)."""
    lines = [f"# {ln}" for ln in comment.splitlines()]
    for k in RERUN_KEYS:
        if cfg.get(k) is not None:
            lines.append(f"{k} = {_toml(cfg[k])}")
    lines.append("")
    lines.append("[set]")
    for name, v in (cfg.get("set") or {}).items():
        lines.append(f"{name} = {_toml(v)}")
    return "\n".join(lines) + "\n"


def run_config_of(attrs: dict) -> dict:
    """The run definition stored in a run file's root attributes; for a file from before ``run_config``,
    rebuilt from scene, preset, seed, arch, precision, every parameter and the simulated time."""
    if attrs.get("run_config"):
        return json.loads(attrs["run_config"])
    cfg = dict(scene=attrs.get("scene"), preset=attrs.get("preset") or None, seed=_int(attrs.get("seed")),
               arch=attrs.get("arch"), precision=attrs.get("precision"), set=json.loads(attrs.get("config", "{}")))
    if attrs.get("result"):
        cfg["duration"] = float(json.loads(attrs["result"]).get("sim_time"))
    return cfg


def _int(v):
    return None if v is None else int(v)
