"""The yaw-rate reference limit shared by every plant's controllers.

A boat turns no faster than its practical yaw-rate limit ``r_max`` (the paper's "physical
limitations on the maximum yaw rate"), and, when ``a_lat_max > 0``, no harder than a
lateral (centripetal) acceleration limit::

    r_lim(u) = min(r_max, a_lat_max / max(u, U_FLOOR_M_S))      (a_lat_max > 0)
    r_lim(u) = r_max                                              (a_lat_max = 0: off)

so that in a steady turn at the limit ``u r = a_lat_max`` where that is the tighter
bound, and the turn radius ``u / r`` goes as ``u^2 / a_lat_max`` at low speed (the
constant limit gives ``u / r_max``).
"""

from usvgnc._jit import kernel

__all__ = ["U_FLOOR_M_S", "yaw_rate_limit"]

U_FLOOR_M_S = 0.2
"""Surge (m/s) below which the lateral-acceleration limit no longer grows: near rest
the rudder has little authority anyway, and the limit stays finite."""


@kernel
def yaw_rate_limit(r_ref_max, a_lat_max, u):
    """``r_lim(u)`` (rad/s) of the module docstring.

    ``r_ref_max`` (rad/s) the constant limit, ``a_lat_max`` (m/s^2, 0: off) the lateral
    acceleration limit, ``u`` (m/s) the surge of the navigation solution.
    """
    if a_lat_max <= 0.0:
        return r_ref_max
    return min(r_ref_max, a_lat_max / max(u, U_FLOOR_M_S))
