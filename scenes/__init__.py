"""The scenes: builders with typed parameters and presets, one module a scene (:class:`.base.Scene`).

:func:`registry` is what the app is handed (the ``taichi_dem.scenes`` entry point of ``pyproject.toml``);
:func:`get` and :func:`names` serve scripts and tests.
"""
from __future__ import annotations

import importlib

from taichi_dem.engine.params import ParameterError

from .base import Scene

_MODULES = ("impact", "bed", "cereal_box", "cereal_convection", "rods_box", "rods_periodic", "shape_segregation",
            "angle_of_repose", "canister")


def registry() -> dict[str, Scene]:
    """Every scene of this package by name, in the order of ``taichi-dem list``."""
    out = {}
    for m in _MODULES:
        mod = importlib.import_module(f"{__name__}.{m}")
        out[mod.SCENE.name] = mod.SCENE
    return out


def names() -> list[str]:
    return list(registry())


def get(name: str) -> Scene:
    scenes = registry()
    if name not in scenes:
        raise ParameterError(f"unknown scene {name!r}; scenes: {', '.join(scenes)}")
    return scenes[name]
