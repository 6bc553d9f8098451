"""The project's error type for bad input; it imports nothing, so every module may raise it
(``vrs_symbolic.params`` re-exports it, the name users import)."""

__all__ = ["ParamError"]


class ParamError(ValueError):
    """A parameter, gain or configuration value is invalid."""


# documented, imported and pickled as vrs_symbolic.params.ParamError (its public name)
ParamError.__module__ = "vrs_symbolic.params"
