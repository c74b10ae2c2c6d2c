"""Vehicle models: the Charlie USV practical model (paper eqs. 1, 5, 6)."""

from usvgnc.vehicles.charlie import (
    CHARLIE_DEFAULT,
    CharlieParams,
    VehicleState,
    actuator_step,
    charlie_derivatives,
    charlie_rk4_step,
    steady_n_for_surge,
)

__all__ = [
    "CHARLIE_DEFAULT",
    "CharlieParams",
    "VehicleState",
    "actuator_step",
    "charlie_derivatives",
    "charlie_rk4_step",
    "steady_n_for_surge",
]
