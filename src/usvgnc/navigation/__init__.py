"""Navigation (SPEC 2.5): simulated GPS, compass and gyro, and an EKF with sea current.

- :mod:`usvgnc.navigation.sensors`: sensor models and pre-drawn noise;
- :mod:`usvgnc.navigation.ekf`: the 7-state filter ``[x, y, psi, u_r, r, c_n, c_e]``;
- :mod:`usvgnc.navigation.step`: :func:`navigation_step`, the per-step kernel the
  closed loop calls.
"""

from usvgnc.navigation.ekf import (
    EkfParams,
    EkfState,
    ExtendedKalmanFilter,
    ekf_params_from_vehicle,
    ekf_predict,
    ekf_solution,
    ekf_update_compass,
    ekf_update_gps,
    ekf_update_gyro,
    initial_ekf_state,
    nees,
)
from usvgnc.navigation.sensors import (
    DEFAULT_SENSORS,
    Measurements,
    SensorNoise,
    SensorParams,
    draw_sensor_noise,
    gps_fix_geodetic,
    gps_fix_ned,
    inject_gps_outlier,
    measure,
)
from usvgnc.navigation.step import (
    NavParams,
    NavReplay,
    NavState,
    initial_nav_state,
    make_nav_params,
    navigation_step,
    replay_navigation,
)

__all__ = [
    "DEFAULT_SENSORS",
    "EkfParams",
    "EkfState",
    "ExtendedKalmanFilter",
    "Measurements",
    "NavParams",
    "NavReplay",
    "NavState",
    "SensorNoise",
    "SensorParams",
    "draw_sensor_noise",
    "ekf_params_from_vehicle",
    "ekf_predict",
    "ekf_solution",
    "ekf_update_compass",
    "ekf_update_gps",
    "ekf_update_gyro",
    "gps_fix_geodetic",
    "gps_fix_ned",
    "initial_ekf_state",
    "initial_nav_state",
    "inject_gps_outlier",
    "make_nav_params",
    "measure",
    "navigation_step",
    "nees",
    "replay_navigation",
]
