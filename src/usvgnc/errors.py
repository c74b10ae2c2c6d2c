"""Exception hierarchy: one base class, value errors for bad configuration and paths."""

__all__ = ["ConfigError", "PathError", "USVError"]


class USVError(Exception):
    """Base class of every error raised on purpose by usvgnc."""


class ConfigError(USVError, ValueError):
    """A configuration (scenario file, parameter set) is invalid.

    The message names the file (when there is one), the key and what is wrong, on one line.
    """


class PathError(USVError, ValueError):
    """A path cannot be built: too few distinct points, NaN, zero length, bad file."""
