"""The application: the ``taichi-dem`` command line and the Python entry points behind it.

Top layer: it uses the engine, io and render, the scenes it is handed (:mod:`.registry`, by default
the installed ``taichi_dem.scenes`` entry points) and :mod:`analysis`. :mod:`.runner` runs a scene
headless (:func:`run_scene`), :mod:`.context` is what a running scene sees (stepping to output times,
particle accounting, signals), :mod:`.render_hook` renders during a run, :mod:`.analyze`,
:mod:`.bench`, :mod:`.convergence` the commands of those names, :mod:`.sweep` (with
:mod:`.sweep_tables`) ``taichi-dem sweep``, the cases of a table run on Dask, :mod:`.commands` the commands that
read files (render, view, profile, rod-angle), :mod:`.cli` the argument parsing and exit codes.
"""
from .bench import run_bench
from .cli import main
from .context import Progress, RunContext, RunInterrupted
from .convergence import run_convergence
from .registry import SceneRegistry, as_registry, installed_scenes
from .render_hook import attach_render_every
from .runner import run_scene

__all__ = ["run_bench", "main", "Progress", "RunContext", "RunInterrupted", "run_convergence", "SceneRegistry",
           "as_registry", "installed_scenes", "attach_render_every", "run_scene"]
