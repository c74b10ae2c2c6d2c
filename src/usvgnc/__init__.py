"""usvgnc: path-following guidance, control and simulation for unmanned surface vehicles.

Implements the system of Bibuli, Bruzzone, Caccia and Lapierre, "Path-Following Algorithms
and Experiments for an Unmanned Surface Vehicle", J. Field Robotics 26(8), 2009.

Layers (an arrow reads "may be imported by")::

    geo -> paths -> guidance, control, vehicles -> navigation -> sim -> metrics
        -> viz -> experiments -> cli
"""

from usvgnc.errors import ConfigError, PathError, USVError

__all__ = ["ConfigError", "PathError", "USVError", "__version__"]
__version__ = "0.1.0"
