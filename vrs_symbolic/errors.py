"""The project's error type for bad input; it imports nothing, so every module may raise it
(``vrs_symbolic.params`` re-exports it, the name users import)."""

__all__ = ["ParamError"]


class ParamError(ValueError):
    """A parameter, gain or configuration value is invalid."""
