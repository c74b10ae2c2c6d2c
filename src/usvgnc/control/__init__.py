"""Dynamic controllers: gain-scheduled PI surge and yaw-rate loops (paper Sec. 3.1)."""

from usvgnc.control.dynamic import ControllerParams, surge_control, yaw_rate_control
from usvgnc.control.pi import pi_step

__all__ = ["ControllerParams", "pi_step", "surge_control", "yaw_rate_control"]
