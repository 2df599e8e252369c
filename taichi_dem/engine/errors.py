"""Errors of the engine that the command line maps to exit codes, importable without Taichi."""


class WorkersStalled(RuntimeError):
    """The persistent kernel's workers did not all reach a barrier within its spin limit
    (:mod:`.persistent`): the run stops (exit code 3) instead of hanging."""
