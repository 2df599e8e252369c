"""One case of a sweep: the state of its files (finished, failed on a guard, partial, absent, or
another run's) and the run of it in a worker process (:func:`run_case`), fresh or resumed."""
from __future__ import annotations

import json
import os
import warnings

from ..engine.params import ParameterError
from .sweep_plan import _jsonable

# ---- the state of a case's files -------------------------------------------------------------------------

def _definition(case: dict) -> dict:
    return dict(scene=case["scene"], preset=case["preset"] or "", config=case["config"], seed=case["seed"],
                duration=case["duration"], arch=case["arch"], precision=case["precision"])


def _file_definition(f) -> dict:
    a = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    rc = json.loads(a.get("run_config", "{}"))
    return dict(scene=a.get("scene"), preset=a.get("preset") or "", config=json.loads(a.get("config", "{}")),
                seed=int(a["seed"]) if "seed" in a else None, duration=rc.get("duration"), arch=a.get("arch"),
                precision=a.get("precision"))


def _failed_path(case: dict) -> str:
    return os.path.splitext(case["path"])[0] + ".failed.json"


def case_state(case: dict) -> tuple[str, dict | None]:
    """("done", result) for a run file holding this case's result; ("failed", row) for a recorded guard
    stop of this case; ("partial", None) for a run file of this case without a result (to resume);
    ("absent", None) for no file (or a .part a killed run left); ("other", reason) for a file of another
    definition or one that cannot be read."""
    import h5py

    from ..io import open_run

    fp = _failed_path(case)
    if os.path.exists(fp):
        with open(fp) as fh:
            rec = json.load(fh)
        if rec.get("definition") == _jsonable(_definition(case)):
            return "failed", rec
    path = case["path"]
    if not os.path.exists(path):
        return "absent", None
    if not h5py.is_hdf5(path):
        return "other", dict(reason="not an HDF5 file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")          # a killed run's file: marked open for writing
            with open_run(path) as f:
                got = _file_definition(f)
                stored = f.attrs.get("result")
    except (OSError, KeyError, ValueError) as e:
        return "other", dict(reason=f"cannot read it ({str(e).splitlines()[0]})")
    want = _jsonable(_definition(case))
    diff = sorted(k for k in want if _jsonable(got.get(k)) != want[k])
    if diff:
        return "other", dict(reason=f"a run of another definition (differs in {', '.join(diff)})")
    if stored is not None:
        return "done", json.loads(stored.decode() if isinstance(stored, bytes) else stored)
    return "partial", None


# ---- one case, in a worker ------------------------------------------------------------------------------

def row_of(case: dict, status: str, result: dict | None = None, message: str = "", attempt: str = "") -> dict:
    """The case's outcome as the worker hands it back: result is the run's JSON (round-tripped)."""
    return dict(name=case["name"], status=status, message=message, result=_jsonable(result or {}), how=attempt)


def run_case(case: dict) -> dict:
    """Run one case to its end in this process and return :func:`row_of`: a fresh run, the resumption of
    a partial run file (its latest checkpoint), or the stored result of a finished one. A guard stop
    (``FloatingPointError``: RunawayError, non-finite values) is status "failed" with its message (and a
    ``NAME.failed.json`` beside the run file, so that a restarted sweep reports it without rerunning);
    bad input found only now is status "error"."""
    from .runner import RunComplete, run_scene

    state, info = case_state(case)
    if state == "done":
        return row_of(case, "ok", info, attempt="finished before")
    if state == "failed":
        return row_of(case, "failed", info.get("result"), info["message"], attempt="failed before")
    try:
        if state == "partial":
            from .registry import as_registry

            if as_registry(None).get(case["scene"]).drive is None:
                try:
                    result = run_scene(resume=case["path"], progress=False, threads=case["threads"])
                except RunComplete as e:
                    result = e.result
                how = "resumed"
            else:
                state = "absent"      # a scene with its own loop cannot resume: from the start
        if state != "partial":
            how = "run"
            result = run_scene(case["scene"], case["preset"], case["overrides"], duration=case["duration"],
                               out=case["path"], seed=case["seed"], progress=False, overwrite=True,
                               threads=case["threads"], arch=case["arch"], precision=case["precision"],
                               checkpoint_every=case["checkpoint_every"])
    except FloatingPointError as e:
        row = row_of(case, "failed", None, str(e).splitlines()[0], attempt="run")
        with open(_failed_path(case), "w") as fh:
            json.dump(dict(definition=_jsonable(_definition(case)), message=row["message"], result={}), fh)
        return row
    except (ParameterError, OSError) as e:
        return row_of(case, "error", None, f"{type(e).__name__}: {str(e).splitlines()[0]}", attempt="run")
    if result.get("interrupted"):
        return row_of(case, "interrupted", result, f"stopped by {result['interrupted']}", attempt=how)
    return row_of(case, "ok", result, attempt=how)
