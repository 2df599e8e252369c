"""What a scene is: typed parameters, named presets, a builder, and what it reports."""
from __future__ import annotations

import dataclasses
from typing import Any, Callable, Sequence

from taichi_dem.engine.params import Param, ParameterError, resolve


@dataclasses.dataclass(frozen=True)
class Scene:
    name: str
    summary: str                      # one line for `taichi-dem list`
    params: Sequence[Param]
    presets: dict                     # name -> {param: value}; must contain "quick"
    build: Callable                   # build(values: dict, rng) -> taichi_dem.engine.model.Model
    duration: Callable                # duration(values) -> default simulated time (s)
    observables: Callable | None = None   # observables(sim, values, history) -> dict (final, JSON-able)
    series: Callable | None = None        # series(sim, values) -> dict of scalars, recorded over time
    drive: Callable | None = None         # custom run loop drive(ctx) (e.g. impact); default generic
    schedule: Callable | None = None      # schedule(values) -> {frames_every, series_every}: defaults (s)
    done: Callable | None = None          # done(sim, values, history) -> bool: the run may end early
    sample_times: Callable | None = None  # sample_times(values, duration) -> times (s) the series are also recorded at,
    #                                       exactly: an observable named for a time is taken at that time
    thesis: str = ""                  # thesis section
    count: Callable | None = None         # count(values) -> particles build() creates, without building:
    #                                       the memory check before anything is allocated (docs/faults.md)

    def resolve(self, preset: str | None = None, overrides: dict | None = None) -> dict[str, Any]:
        base = {}
        if preset is not None:
            if preset not in self.presets:
                raise ParameterError(f"scene {self.name} has no preset {preset!r}; presets: "
                                     f"{', '.join(self.presets)}")
            base = self.presets[preset]
        return resolve(self.params, base, overrides or {})
