"""taichi-dem: discrete element method for spheres and spherocylinders in Taichi.

Four layers, each a subpackage; imports run one way, from the top down::

    app/      the command line and Python entry points: run a scene, analyze, bench, convergence
      |       (finds scenes through a registry it is handed: the ``taichi_dem.scenes`` entry points)
    render/   offscreen renderer, colours, framing, images of run files, the viewer
      |
    io/       the HDF5 run file and its checkpoint (SPEC §5)
      |
    engine/   model (what a scene is), state (what changes), the DEM step and its physics

Beside the package in the source tree, installed inside it: ``scenes/`` is ``taichi_dem.scenes`` (builds
models with the engine, renders with render/ where a scene measures from images); ``analysis/`` is
``taichi_dem.analysis`` (pure NumPy/OpenCV, imports nothing else of taichi-dem). pyproject.toml maps them
(setuptools ``package-dir``); the top-level names ``scenes`` and ``analysis`` of earlier versions are gone.
docs/architecture.md draws the step and says where to add a wall, a scene, an observable.

The Python API (docs/api.md), for scripts and notebooks:

- :func:`run` ``(scene, preset=None, **overrides) -> (result, run)``: a scene run as ``taichi-dem run``;
- :class:`Simulation` ``(scene, preset=None, **overrides)``: a scene stepped from Python
  (``sim.run(0.1)``, ``sim.time``, ``sim.state()``, ``sim.set_state(...)``, ``sim.add``,
  ``sim.remove``, ``sim.forces()``, ``sim.contacts()``, ``sim.every(n, fn)``);
- :func:`open_run` ``(path) -> Run``: a run file's frames, series, config and result;
- :class:`Model`, :class:`Particles`, :class:`ContactLaw`, ..., :class:`Scene` to write a scene of one's own;
  ``taichi_dem.scenes.registry()`` the built-in scenes.

Importing the package does not initialise Taichi (nor import it): these names load on first use, and
Taichi starts in the API's entry points; see :mod:`taichi_dem.engine.runtime`.
"""
import os as _os

# keep stdout for results: no Taichi banner, warnings and errors only (user settings win)
_os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")
_os.environ.setdefault("TI_LOG_LEVEL", "warn")

__version__ = "0.1.0"

# the API, loaded on first use: ``import taichi_dem`` stays light (no Taichi)
_API = {"run": "taichi_dem.app.api", "Simulation": "taichi_dem.app.api", "open_run": "taichi_dem.app.api",
        "Run": "taichi_dem.io.run", "Model": "taichi_dem.engine", "Particles": "taichi_dem.engine",
        "ContactLaw": "taichi_dem.engine", "Plane": "taichi_dem.engine", "Cylinder": "taichi_dem.engine",
        "Vibration": "taichi_dem.engine", "Param": "taichi_dem.engine", "ParameterError": "taichi_dem.engine",
        "Scene": "taichi_dem.scenes.base"}
# subpackages reachable as attributes without their own import (``taichi_dem.scenes.registry()``)
_SUBPACKAGES = ("app", "engine", "io", "render", "scenes", "analysis")
__all__ = ["run", "Simulation", "open_run", "Run", "Scene", "scenes", "analysis", "Model", "Particles", "ContactLaw", "Plane", "Cylinder",
           "Vibration", "Param", "ParameterError", "__version__"]


def __getattr__(name):
    import importlib

    if name in _API:
        return getattr(importlib.import_module(_API[name]), name)
    if name in _SUBPACKAGES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module 'taichi_dem' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_API) | set(_SUBPACKAGES))
