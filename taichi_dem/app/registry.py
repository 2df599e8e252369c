"""Where the app finds its scenes: a registry it is handed, or the scenes installed packages declare.

The app never imports ``scenes/`` (the layer that builds on the engine) by name. A package offers
scenes through an entry point in the group ``taichi_dem.scenes`` that names a mapping of scene
name -> scene, or a callable returning one; taichi-dem declares its own (``pyproject.toml``:
``builtin = "taichi_dem.scenes:registry"``), and a user's package can add more the same way. A scene is any
object with the attributes of :class:`taichi_dem.scenes.base.Scene` (name, summary, params, presets, build,
duration, observables, series, drive, thesis, resolve).
"""
from __future__ import annotations

import difflib
from collections.abc import Mapping
from importlib import metadata

from ..engine.params import ParameterError

GROUP = "taichi_dem.scenes"


class SceneRegistry(Mapping):
    """Scenes by name, in the order given."""

    def __init__(self, scenes: Mapping):
        self._scenes = dict(scenes)

    def __getitem__(self, name):
        return self._scenes[name]

    def __iter__(self):
        return iter(self._scenes)

    def __len__(self):
        return len(self._scenes)

    def names(self) -> list[str]:
        return list(self._scenes)

    def get(self, name: str):
        """The scene ``name``; ParameterError (one line, with the nearest name) if there is none."""
        if name not in self._scenes:
            near = difflib.get_close_matches(str(name), self._scenes, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ParameterError(f"unknown scene {name!r}{hint}; scenes: {', '.join(self._scenes)}")
        return self._scenes[name]

    @classmethod
    def installed(cls) -> "SceneRegistry":
        """Every scene declared in the ``taichi_dem.scenes`` entry points, taichi-dem's own first."""
        eps = sorted(metadata.entry_points(group=GROUP), key=lambda ep: (ep.name != "builtin", ep.name))
        if not eps:
            raise ParameterError(f"no scenes are installed (no entry point in group {GROUP!r}); install taichi-dem "
                                 "with pip install -e . or hand the app a SceneRegistry")
        found = {}
        for ep in eps:
            obj = ep.load()
            found.update(obj() if callable(obj) else obj)
        return cls(found)


_installed: SceneRegistry | None = None


def installed_scenes() -> SceneRegistry:
    """:meth:`SceneRegistry.installed`, read once per process."""
    global _installed
    if _installed is None:
        _installed = SceneRegistry.installed()
    return _installed


def as_registry(scenes: Mapping | None = None) -> SceneRegistry:
    """``scenes`` as a :class:`SceneRegistry`; None: the installed scenes."""
    if scenes is None:
        return installed_scenes()
    return scenes if isinstance(scenes, SceneRegistry) else SceneRegistry(scenes)
