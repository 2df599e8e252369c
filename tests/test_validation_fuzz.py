"""Property-based test of input validation (issue 6, item 3): random configurations and random
``--set`` strings thrown at every scene's resolve()/build() and at ``taichi-dem run``: the answer is
a value, or a one-line ParameterError (CLI: exit code 2 and one line), never a traceback; nothing
compiles."""
import contextlib
import io
import math
import os
import tempfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taichi_dem import scenes
from taichi_dem.app import cli
from taichi_dem.engine import runtime
from taichi_dem.engine.params import ParameterError, parse_set

NAMES = scenes.names()
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

anything = st.recursive(
    st.none() | st.booleans() | st.integers(-10 ** 30, 10 ** 30) | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=2),
    max_leaves=4)


def one_line(e: ParameterError):
    msg = str(e)
    assert msg and "\n" not in msg and "Traceback" not in msg, msg


@st.composite
def configs(draw):
    sc = scenes.get(draw(st.sampled_from(NAMES)))
    names = [p.name for p in sc.params]
    keys = draw(st.lists(st.sampled_from(names) | st.text(max_size=10), max_size=4))
    cfg = {k: draw(anything | st.text(max_size=8)) for k in keys}
    preset = draw(st.none() | st.sampled_from(list(sc.presets)) | st.text(max_size=6))
    return sc, preset, cfg


@SETTINGS
@given(configs())
def test_resolve_random_configs(case):
    sc, preset, cfg = case
    try:
        values = sc.resolve(preset, cfg)
    except ParameterError as e:
        one_line(e)
        return
    for p in sc.params:                          # accepted: typed and in range
        v = values[p.name]
        assert isinstance(v, p.kind)
        if p.kind in (int, float):
            assert math.isfinite(v) and (p.lo is None or v >= p.lo) and (p.hi is None or v <= p.hi)
        if p.choices:
            assert v in p.choices


@SETTINGS
@given(st.sampled_from(NAMES), st.lists(st.text(max_size=20) | st.builds(lambda k, v: f"{k}={v}", st.text(max_size=10),
                                                                          st.text(max_size=10)), max_size=4))
def test_random_set_strings(name, items):
    sc = scenes.get(name)
    try:
        sc.resolve("quick", parse_set(items))
    except ParameterError as e:
        one_line(e)


@st.composite
def near_quick(draw):
    """The quick preset with a few parameters scaled or replaced (sizes stay small): resolve and build."""
    sc = scenes.get(draw(st.sampled_from(NAMES)))
    base = sc.resolve("quick")
    cfg = dict(sc.presets["quick"])
    for p in draw(st.lists(st.sampled_from(list(sc.params)), max_size=3)):
        d = base[p.name]
        if p.kind is float:
            cfg[p.name] = draw(st.sampled_from([0.0, -d, d * draw(st.floats(0.3, 2.0)), float("nan")]))
        elif p.kind is int:
            cfg[p.name] = draw(st.sampled_from([0, -1, max(1, d // 2), d + 1, 2 * d]))
        elif p.kind is bool:
            cfg[p.name] = draw(st.booleans())
        elif p.choices:
            cfg[p.name] = draw(st.sampled_from(list(p.choices) + ["bogus"]))
    return sc, cfg


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(near_quick())
def test_build_near_the_quick_preset(case):
    sc, cfg = case
    try:
        values = sc.resolve(None, cfg)
        model = sc.build(values, np.random.default_rng(0))
        model.validate()
    except ParameterError as e:
        one_line(e)


@st.composite
def invalid_set(draw):
    """(scene, key=value) where the value is certainly rejected: out of range, wrong type, not a
    choice, or an unknown key."""
    sc = scenes.get(draw(st.sampled_from(NAMES)))
    p = draw(st.sampled_from(list(sc.params)))
    bad = None
    if p.kind in (int, float):
        opts = ["nan", "inf", "-inf", "abc", "", "1e999", "--", "0x1g", "[1]"]
        if p.lo is not None:
            opts.append(repr(p.lo - draw(st.floats(1e-3, 1e6))) if p.kind is float else str(int(p.lo) - 1))
            if p.lo_open:
                opts.append(repr(float(p.lo)))
        if p.hi is not None:
            opts.append(repr(p.hi + draw(st.floats(1e-3, 1e6))) if p.kind is float else str(int(p.hi) + 1))
        if p.kind is int:
            opts += ["1.5", "2e0"]
        bad = draw(st.sampled_from(opts))
    elif p.kind is bool:
        bad = draw(st.text(max_size=6).filter(lambda s: s.strip().lower() not in
                                              ("1", "true", "yes", "on", "0", "false", "no", "off")))
    elif p.choices:
        bad = draw(st.text(max_size=8).filter(lambda s: s.strip() not in p.choices))
    if bad is None or draw(st.booleans()) and draw(st.booleans()):
        key = draw(st.from_regex(r"[a-z_]{1,12}", fullmatch=True).filter(lambda k: k not in {q.name for q in sc.params}))
        return sc.name, key, f"{key}={draw(st.text(max_size=6))}"
    return sc.name, p.name, f"{p.name}={bad}"


@pytest.fixture
def no_compile(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("an invalid --set reached runtime.init")
    monkeypatch.setattr(runtime, "init", refuse)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(invalid_set(), st.booleans())
def test_cli_run_rejects_invalid_values_with_one_line_and_exit_2(no_compile, case, with_preset):
    name, key, item = case
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "x.h5")
        err = io.StringIO()
        argv = ["run", name, "--set", item, "--out", out] + (["--preset", "quick"] if with_preset else [])
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = cli.main(argv)
        lines = err.getvalue().splitlines()
        assert rc == 2, (argv, lines)
        assert len(lines) == 1 and lines[0].startswith("taichi-dem: error: ") and "Traceback" not in lines[0]
        assert repr(key) in lines[0] or key in lines[0]
        assert not os.listdir(d)
