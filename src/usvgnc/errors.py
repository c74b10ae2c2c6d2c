"""Exception hierarchy: one base class, value errors for bad configuration and paths, a
fault of a run, and an output that cannot be written."""

__all__ = ["ConfigError", "OutputError", "PathError", "RunFault", "USVError"]


class USVError(Exception):
    """Base class of every error raised on purpose by usvgnc."""


class ConfigError(USVError, ValueError):
    """A configuration (scenario file, parameter set) is invalid.

    The message names the file (when there is one), the key and what is wrong, on one line.
    """


class PathError(USVError, ValueError):
    """A path cannot be built: too few distinct points, NaN, zero length, bad file."""


class RunFault(USVError):  # noqa: N818 (a fault of the run, not of the caller)
    """A run went outside physics: a non-finite state, or a speed beyond its bound.

    Raised instead of returning (or writing) a trajectory that holds NaN or an absurd
    speed; the command line exits with status 3. The message is one line that names the
    scenario, the instant and what happened, e.g. ``scenario.toml: at t = 41.3 s the
    vehicle state became non-finite (x = nan)``.

    Attributes
    ----------
    t_s : float or None
        Time of the first faulty record (s).
    quantity : str or None
        The trajectory column found faulty (``"x"``, ``"s_dot"``, ``"U"``, ...).
    value : float or None
        Its value there.
    """

    def __init__(self, message: str, *, t_s: float | None = None,
                 quantity: str | None = None, value: float | None = None) -> None:
        super().__init__(message)
        self.t_s = t_s
        self.quantity = quantity
        self.value = value

    def __reduce__(self):
        return _run_fault, (str(self), self.t_s, self.quantity, self.value)


class OutputError(USVError, OSError):
    """An output cannot be written: no permission, no space, a read-only file system.

    The message is one line naming the directory and the system's reason; nothing of the
    output was left behind (the command line exits with status 2). Also an
    :class:`OSError`, so that code catching that keeps working.
    """


def _run_fault(message, t_s, quantity, value) -> RunFault:
    """Rebuild a pickled :class:`RunFault` (a worker process's fault keeps its fields)."""
    return RunFault(message, t_s=t_s, quantity=quantity, value=value)
