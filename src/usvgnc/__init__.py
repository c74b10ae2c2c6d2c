"""usvgnc: path-following guidance, control and simulation for unmanned surface vehicles.

Implements the system of Bibuli, Bruzzone, Caccia and Lapierre, "Path-Following Algorithms
and Experiments for an Unmanned Surface Vehicle", J. Field Robotics 26(8), 2009.

The Python API (:mod:`usvgnc.api`)::

    import usvgnc
    run = usvgnc.simulate("scenario.toml", guidance={"psi_a_deg": 30})
    run.trajectory, run.metrics, run.plot(), run.save("out")
    path = usvgnc.paths.spline([[0, 0], [100, 40], [200, 0]])
    runs = usvgnc.campaign("campaign.toml")

Layers (an arrow reads "may be imported by")::

    geo -> paths -> guidance, control, vehicles -> navigation -> sim -> metrics
        -> viz -> experiments -> runtime -> api -> web -> cli

``simulate``, ``campaign``, ``Run`` and ``paths`` are loaded on first use, so that
importing any part of the package (or ``usvgnc --version``) does not load them all.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from usvgnc.errors import ConfigError, OutputError, PathError, RunFault, USVError

if TYPE_CHECKING:
    from usvgnc import paths
    from usvgnc.api import Run, campaign, simulate

__all__ = ["ConfigError", "OutputError", "PathError", "Run", "RunFault", "USVError",
           "__version__", "campaign", "paths", "simulate"]
__version__ = "0.1.0"

_LAZY = {"simulate": "usvgnc.api", "campaign": "usvgnc.api", "Run": "usvgnc.api"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    if name == "paths":
        return importlib.import_module("usvgnc.paths")
    raise AttributeError(f"module 'usvgnc' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
