"""The run's progress line (taichi_dem.app.context.Progress): its rate and ETA, also for a resumed run,
whose clock and step count do not start at zero."""
import re

import pytest


@pytest.fixture
def clock(monkeypatch):
    from taichi_dem.app import context

    now = [100.0]
    monkeypatch.setattr(context._time, "perf_counter", lambda: now[0])
    return now


def _line(capsys):
    err = capsys.readouterr().err
    m = re.search(r"t = ([\d.]+) / ([\d.]+) s\s+(\S+) particle-steps/s\s+ETA (\d+) s", err)
    assert m, err
    return float(m[1]), float(m[3]), int(m[4])


def test_rate_and_eta_of_a_fresh_run(clock, capsys):
    from taichi_dem.app.context import Progress

    p = Progress(10.0, 1000, every=0.0)
    clock[0] += 20.0                       # 20 s of wall time: 2 of 10 simulated seconds, 4000 steps
    p.update(2.0, 4000, force=True)
    t, rate, eta = _line(capsys)
    assert t == 2.0 and rate == pytest.approx(1000 * 4000 / 20.0, rel=1e-3) and eta == 80


def test_a_resumed_run_counts_from_where_it_resumed(clock, capsys):
    """Resumed at t = 4 s after 8000 steps; 20 s later it is at 5 s and 10 000 steps: 2000 steps in
    20 s, and 5 s left at 1 s per 20 s is 100 s (counted from 0 it said 8.0e5 and 20 s)."""
    from taichi_dem.app.context import Progress

    p = Progress(10.0, 1000, every=0.0)
    p.resume_from(4.0, 8000)
    clock[0] += 20.0
    p.update(5.0, 10_000, force=True)
    t, rate, eta = _line(capsys)
    assert t == 5.0 and rate == pytest.approx(1000 * 2000 / 20.0, rel=1e-3) and eta == 100
