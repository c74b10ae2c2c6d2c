"""Scenario files (SPEC 3.3): validated TOML configuration of one simulated run.

Every key has a documented default except ``[path]``; unknown keys are errors. Degrees
appear only here, in keys suffixed ``_deg`` (or ``_deg_s`` for rates); everything is
converted to SI radians when the run is built. Validation errors become one
:class:`~usvgnc.errors.ConfigError` line naming the file, the dotted key and the problem.

Validation is a contract: every number is finite and inside the physical range its
field's description states (for a 2-5 m USV); types are strict (``dt = "0.1"`` or
``adaptation = "false"`` are errors; an integer is a valid float); and the keys must agree
with each other (:func:`parse_scenario`): the vehicle's parameters make a boat, the current
is slower than the commanded surge, the integration step resolves the vehicle's fastest
mode and the controllers' bandwidths, the path point's gain suits the guidance period,
``end = "loop"`` for more than one traversal needs a closed path, and the record fits in
memory.
"""

from __future__ import annotations

import inspect
import itertools
import math
import tomllib
from pathlib import Path as FsPath
from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    Field,
    ValidationError,
    create_model,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from usvgnc._validation import (
    LAX,
    MAX_COORD_M,
    MAX_NESTING,
    MAX_PATH_LENGTH_M,
    MAX_POINTS,
    MAX_RECORD_ROWS,
    STRICT,
    UnreadableFileError,
    clean,
    first_error,
    nesting_depth,
    one_line,
    read_text_file,
)
from usvgnc.control import CONTROLLERS
from usvgnc.errors import ConfigError, PathError
from usvgnc.guidance import LAWS, LapierreSection
from usvgnc.navigation.ekf import ekf_params_from_vehicle
from usvgnc.paths import builders
from usvgnc.paths.core import Path
from usvgnc.paths.io import load_path_file
from usvgnc.sim.kernel import COLUMNS, DELAY_SLOTS
from usvgnc.vehicles import PLANTS
from usvgnc.vehicles.plant import surge_acceleration_du, yaw_acceleration_dr

__all__ = ["Scenario", "build_path", "check_scenario", "load_scenario", "open_loop_problem",
           "parse_scenario", "read_toml"]

RK4_STABLE_STEP = 2.5
"""Largest ``lambda dt`` allowed for the vehicle's fastest mode: classical RK4 is stable on
the negative real axis up to 2.785."""

LOOP_STEP = 1.5
"""Largest ``omega dt`` of a dynamic controller's loop (its natural frequency times the
step): beyond it the discrete PI loop no longer has the poles it was designed for."""

FILTER_STEP = 1.5
"""Largest ``lambda h`` of the EKF's covariance step (second-order ``Phi``, stable up to 2)."""

TRACKING_STEP = 1.0
"""Largest ``k T`` of a path point's tracking gain (``k2``, ``k_s``) times the guidance
period: the update ``e <- (1 - k T) e`` of its along-path error must not overshoot."""


class _Section(BaseModel):
    model_config = STRICT


def _refuse(message: str) -> PydanticCustomError:
    """A validator's error whose message is the problem itself (no "Value error, ")."""
    return PydanticCustomError("usvgnc_refused", message)


Metres = Annotated[float, Field(ge=-MAX_COORD_M, le=MAX_COORD_M)]
"""A local NED coordinate (m), within +-100 km of the origin."""
Point = Annotated[tuple[Metres, Metres], LAX]
"""An ``[x, y]`` pair (m, north and east)."""
Points = Annotated[list[Point], LAX, Field(min_length=2, max_length=MAX_POINTS)]
Degrees = Annotated[float, Field(ge=-360, le=360)]
"""An angle (deg) within one turn either way."""
Latitude = Annotated[float, Field(ge=-90, le=90)]
Longitude = Annotated[float, Field(ge=-180, le=180)]
LatLon = Annotated[tuple[Latitude, Longitude], LAX]


class VehicleSection(_Section):
    """``[vehicle]``: the plant (a registered model) and overrides of its parameters.

    ``params`` is checked against the chosen plant's overrides (for Charlie,
    :class:`~usvgnc.vehicles.charlie.CharlieOverrides`) when the scenario is parsed."""

    model: Literal[tuple(PLANTS)] = "charlie"
    sway: bool = Field(False, description="enable the leeway (sway) model (Charlie)")
    params: dict = Field(default_factory=dict, description="the plant's parameter overrides")

    def plant_params(self):
        """The plant's parameter record: its defaults with these overrides."""
        plant = PLANTS[self.model]
        return plant.overrides.model_validate(self.params).apply(plant.defaults, self.sway)


class InitialSection(_Section):
    """``[initial]``: initial state; position and heading default to the path start."""

    x: Metres | None = Field(None, description="north (m), within +-100 km; default: path "
                                                "start")
    y: Metres | None = Field(None, description="east (m), within +-100 km; default: path "
                                                "start")
    psi_deg: Degrees | None = Field(None, description="heading (deg), -360 to 360; default: "
                                                      "path tangent")
    u: float = Field(1.0, ge=0, le=3, description="surge relative to water (m/s), 0 to 3")


class CurrentSection(_Section):
    """``[current]``: sea current (m/s), constant (``north``, ``east``) plus, when
    ``sigma_m_s > 0``, a slowly varying part: per component a first-order Gauss-Markov
    process of standard deviation ``sigma_m_s`` and correlation time ``tau_s``
    (:func:`usvgnc.sim.disturbance.current_step`). Its speed, the constant part plus three
    standard deviations of each component, must stay below the surge the vehicle is
    commanded (``speed.u_bar``, at most the vehicle's top speed)."""

    north: float = Field(0.0, ge=-2, le=2, description="m/s, -2 to 2")
    east: float = Field(0.0, ge=-2, le=2, description="m/s, -2 to 2")
    sigma_m_s: float = Field(0.0, ge=0, le=0.5,
                             description="standard deviation of the varying part, per "
                                         "component (m/s), 0 (constant current) to 0.5")
    tau_s: float = Field(300.0, ge=10, le=86400,
                         description="correlation time of the varying part (s), 10 to "
                                     "86400")


TurnRadius = Field(10.0, ge=0.1, le=10_000, description="corner radius (m), 0.1 to 10,000")


class LinePath(_Section):
    kind: Literal["line"]
    points: Annotated[tuple[Point, Point], LAX] = Field(
        description="[[x0, y0], [x1, y1]] (m), within +-100 km")


class PointsPath(_Section):
    kind: Literal["points"]
    points: Points = Field(description="the path samples [[x, y], ...] (m)")


def _chord_length(points) -> float:
    return sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(points))


class _ResampledPath(_Section):
    """A path resampled every 0.5 m: its length is limited (MAX_PATH_LENGTH_M)."""

    @model_validator(mode="after")
    def _not_too_long(self):
        length = _chord_length(self.points)
        if length > MAX_PATH_LENGTH_M:
            raise _refuse(f"the points span {length / 1000:,.1f} km of path, more than "
                          f"the {MAX_PATH_LENGTH_M / 1000:,.0f} km a {self.kind} may "
                          "have (it is sampled every 0.5 m)")
        return self


class PolylinePath(_ResampledPath):
    kind: Literal["polyline"]
    points: Points = Field(description="waypoints [[x, y], ...] (m)")
    turn_radius: float = TurnRadius


class SplinePath(_ResampledPath):
    kind: Literal["spline"]
    points: Points = Field(description="points to pass through [[x, y], ...] (m)")


class ArcPath(_Section):
    kind: Literal["arc"]
    center: Point
    radius: float = Field(ge=0.1, le=10_000, description="m, 0.1 to 10,000")
    start_deg: Degrees = Field(0.0, description="bearing of the start point from the centre "
                                                "(deg), -360 to 360")
    sweep_deg: float = Field(ge=-3600, le=3600, description="swept angle, positive clockwise "
                                                            "(deg), non-zero, -3600 to 3600")

    @model_validator(mode="after")
    def _nonzero_sweep(self):
        if self.sweep_deg == 0.0:
            raise ValueError("sweep_deg must be non-zero")
        length = self.radius * math.radians(abs(self.sweep_deg))
        if length > MAX_PATH_LENGTH_M:
            raise _refuse(f"radius x sweep is {length / 1000:,.1f} km of arc, more than "
                          f"the {MAX_PATH_LENGTH_M / 1000:,.0f} km an arc may have")
        if length < 0.01:
            raise _refuse(f"radius x sweep is {length:.3g} m of arc: at least 1 cm")
        return self


class BellPath(_Section):
    kind: Literal["bell"]
    variant: Literal["paper", "sharp"] = "paper"
    origin: Point = Field((0.0, 0.0), description="start of the lead-in [x, y] (m)")
    heading_deg: Degrees = Field(0.0, description="direction of the base line (deg)")


class FilePath(_Section):
    """``[path] kind = "file"``: a path file (see :mod:`usvgnc.paths.io` for the formats).

    ``as_waypoints`` says what the file's points are: ``true`` corners joined by straight
    legs and rounded at ``turn_radius``, ``false`` the path's samples; left out, as the
    format says (waypoints for GPX routes, ``.plan`` and ``.waypoints``; samples for CSV,
    GeoJSON and GPX tracks)."""

    kind: Literal["file"]
    file: str = Field(min_length=1, max_length=4096,
                      description="the file, relative to the scenario file")
    origin: LatLon | None = Field(None, description="[lat, lon] of the NED origin (deg)")
    turn_radius: float = Field(10.0, ge=0.1, le=10_000,
                               description="corner radius for waypoint lists (m), 0.1 to "
                                           "10,000")
    as_waypoints: bool | None = Field(
        None, description="the points are waypoints (true) or samples (false); default: "
                          "as the file format says")

    @field_validator("file")
    @classmethod
    def _plain_name(cls, value: str) -> str:
        if "\x00" in value:
            raise _refuse("the file name contains a NUL byte")
        return value


PathSection = Annotated[
    LinePath | PointsPath | PolylinePath | SplinePath | ArcPath | BellPath | FilePath,
    Field(discriminator="kind"),
]


def _law_tables() -> dict:
    """One ``[guidance.<law>]`` table per registered law whose keys are not top-level."""
    return {spec.name: (spec.section, Field(default_factory=spec.section,
                                            description=spec.summary))
            for spec in LAWS.values() if not spec.top_level}


class _GuidanceBase(LapierreSection):
    """``[guidance]``: which law, its rate, the paper's law's gains (eqs. 7-9) in the
    table itself and every other law's parameters in ``[guidance.<law>]``."""

    model_config = STRICT

    law: Literal[tuple(LAWS)] = "lapierre"
    rate_hz: float = Field(10.0, ge=0.01, le=1000, description="guidance rate (Hz), 0.01 to "
                                                               "1000, dividing 1/dt")

    def law_params(self):
        """The chosen law's SI parameter record."""
        spec = LAWS[self.law]
        section = self if spec.top_level else getattr(self, spec.name)
        return section.to_params()

    def law_section(self):
        """The chosen law's table (``[guidance]`` itself for the paper's law)."""
        spec = LAWS[self.law]
        return self if spec.top_level else getattr(self, spec.name)


GuidanceSection = create_model("GuidanceSection", __base__=_GuidanceBase, **_law_tables())


class SpeedSection(_Section):
    """``[speed]``: heuristic speed adaptation (paper eqs. 10-11)."""

    u_bar: float = Field(1.0, gt=0, le=3, description="desired surge (m/s), up to 3")
    adaptation: bool = True
    u_min: float = Field(0.6, gt=0, le=3, description="m/s, up to 3, < u_max")
    u_max: float = Field(1.0, gt=0, le=3, description="m/s, up to 3")
    horizon: float = Field(15.0, ge=0, le=1000, description="curvature preview h (m), 0 to "
                                                            "1000")
    r_sat_deg_s: float = Field(7.5, ge=0.1, le=90, description="r* at which eq. 10 gives "
                                                               "u_min (deg/s), 0.1 to 90")
    k_u: float = Field(20.0, ge=0, le=1000, description="curvature sensitivity of eq. 11 (m), "
                                                        "0 to 1000")

    @model_validator(mode="after")
    def _ordered(self):
        if not self.u_min < self.u_max:
            raise ValueError(f"u_min ({self.u_min}) must be < u_max ({self.u_max})")
        if self.u_bar < self.u_min:
            raise ValueError(f"u_bar ({self.u_bar}) must be >= u_min ({self.u_min})")
        return self


class ControlSection(_Section):
    """``[control]``: closed-loop poles and limits of the dynamic controllers.

    Every key defaults to the plant's own design (Charlie: ``omega_u`` 0.5, ``zeta_u`` 1.0,
    ``omega_r`` 0.2 and ``yaw_rate_limit_deg_s`` 6.20713, both calibrated against the
    paper's straight-line trials, ``docs/calibration.md``; ``zeta_r`` 0.9; the Otter:
    ``docs/otter-model.md``). A loop's natural frequency times ``simulation.dt`` may not
    exceed 1.5 (the discrete loop would not hold its design)."""

    omega_u: float | None = Field(None, ge=0.01, le=10,
                                  description="surge loop natural frequency (rad/s), 0.01 to "
                                              "10")
    zeta_u: float | None = Field(None, ge=0.1, le=10, description="surge loop damping ratio, "
                                                                  "0.1 to 10")
    omega_r: float | None = Field(None, ge=0.01, le=10,
                                  description="yaw-rate loop natural frequency (rad/s), 0.01 "
                                              "to 10")
    zeta_r: float | None = Field(None, ge=0.1, le=10, description="yaw-rate loop damping "
                                                                  "ratio, 0.1 to 10")
    yaw_rate_limit_deg_s: float | None = Field(None, ge=0.1, le=90,
                                               description="|r*| limit (deg/s), 0.1 to 90")
    lateral_accel_limit_m_s2: float = Field(
        0.0, ge=0, le=2,
        description="lateral (centripetal) acceleration limit of turns: |r*| <= a / "
                    "max(u, 0.2 m/s) on top of yaw_rate_limit_deg_s (m/s^2), 0 (off) to 2")
    delay_s: float = Field(0.0, ge=0, le=1.5,
                           description="transport delay from the controllers to the "
                                       "actuators (computation, radio links; s), 0 to 1.5, "
                                       "a whole number of steps dt, at most "
                                       f"{DELAY_SLOTS - 1} steps")

    def design(self, default):
        """``default`` (a plant's :class:`~usvgnc.control.ControlDesign`) with these keys."""
        over = {k: v for k, v in self.model_dump().items()
                if v is not None and k != "delay_s"}
        if "yaw_rate_limit_deg_s" in over:
            over["r_ref_max"] = math.radians(over.pop("yaw_rate_limit_deg_s"))
        over["a_lat_max"] = over.pop("lateral_accel_limit_m_s2")
        return default._replace(**over)


Seconds = Annotated[float, Field(ge=0, le=86400)]


class GpsOutage(_Section):
    """``[[navigation.gps_outage]]``: no GPS fix for ``start <= t < end`` (s)."""

    start: Seconds = Field(description="s, 0 to 86400")
    end: Seconds = Field(description="s, 0 to 86400, > start")

    @model_validator(mode="after")
    def _ordered(self):
        if not self.end > self.start:
            raise ValueError(f"end ({self.end}) must be > start ({self.start})")
        return self


class FilterSection(_Section):
    """``[navigation.filter]``: EKF tuning (defaults in ``docs/navigation.md``)."""

    q_pos: float = Field(1e-3, ge=1e-8, le=10, description="position disturbance (m^2/s), "
                                                          "1e-8 to 10")
    q_psi: float = Field(1e-6, ge=1e-12, le=1, description="heading disturbance (rad^2/s), "
                                                          "1e-12 to 1")
    q_u: float = Field(1e-3, ge=1e-8, le=1, description="eq. 5 model error (m^2/s^3), 1e-8 "
                                                       "to 1")
    q_r: float = Field(1e-4, ge=1e-10, le=1, description="eq. 6 model error (rad^2/s^3), "
                                                        "1e-10 to 1")
    q_current: float = Field(1e-6, ge=1e-12, le=1, description="current random walk "
                                                              "(m^2/s^3), 1e-12 to 1")
    gate_prob: float = Field(0.999, ge=0.5, le=0.999999,
                             description="chi-square gate probability, 0.5 to 0.999999")
    leeway: bool = Field(True, description="model the vehicle's leeway v_r = -k_v u_r r "
                                           "in the process model when [vehicle] sway is on")
    compensate_gps_latency: bool = Field(
        True, description="compensate the GPS latency (navigation.gps_latency_s) in the "
                          "measurement model; false: the fix is taken as current")
    surge_drag_scale: float = Field(
        1.0, ge=0.5, le=2.0,
        description="the filter's surge model has the vehicle's drag coefficients times "
                    "this factor (an identification error of its open-loop surge "
                    "predictor; 1: the vehicle's own model), 0.5 to 2")


class NavigationSection(_Section):
    """``[navigation]``: ``ideal`` feeds the true state to guidance and control; ``ekf``
    the estimate of the extended Kalman filter from simulated GPS, compass and gyro."""

    mode: Literal["ideal", "ekf"] = "ideal"
    gps_rate_hz: float = Field(1.0, ge=0.01, le=100, description="Hz, 0.01 to 100")
    gps_sigma_m: float = Field(1.0, ge=0, le=100, description="m, 0 to 100")
    gps_latency_s: float = Field(0.0, ge=0, le=5, description="s, 0 to 5")
    gps_outlier_prob: float = Field(0.0, ge=0, le=0.5,
                                    description="probability that a fix is an outlier, 0 to "
                                                "0.5")
    gps_outlier_m: float = Field(50.0, ge=0, le=1000, description="outlier displacement (m), "
                                                                  "0 to 1000")
    compass_rate_hz: float = Field(10.0, ge=0.01, le=1000, description="Hz, 0.01 to 1000")
    compass_sigma_deg: float = Field(1.0, ge=0, le=45, description="deg, 0 to 45")
    compass_bias_deg: float = Field(0.0, ge=-45, le=45, description="deg, -45 to 45")
    compass_tau_s: float = Field(0.0, ge=0, le=5,
                                 description="time constant of the compass's first-order "
                                             "low-pass (damping, output filter; not modelled "
                                             "by the filter), s, 0 (none) to 5")
    gyro_rate_hz: float = Field(10.0, ge=0, le=1000, description="Hz, 0 (no gyro) to 1000")
    gyro_sigma_deg_s: float = Field(0.2, ge=0, le=45, description="deg/s, 0 to 45")
    gps_outage: Annotated[tuple[GpsOutage, ...], LAX, Field(max_length=10_000)] = ()
    gps_timeout_s: float = Field(10.0, ge=0.1, le=3600,
                                 description="no fix for this long: safe action (s), 0.1 to "
                                             "3600")
    degraded_action: Literal["hold", "stop"] = Field(
        "hold", description="hold: slow down and hold heading; stop: propellers off")
    degraded_speed: float = Field(0.6, gt=0, le=3, description="surge while holding (m/s), "
                                                               "up to 3")
    filter: FilterSection = FilterSection()


class MissionSection(_Section):
    """``[mission]``: what happens at the path end; or a line-inversion trial."""

    kind: Literal["path", "line_inversion"] = "path"
    maneuvers: int = Field(6, ge=1, le=1000, description="line inversions (U-turns), 1 to "
                                                         "1000")
    steady_s: float = Field(60.0, ge=0.1, le=3600,
                            description="steady state before each inversion (s), 0.1 to 3600")
    steady_band_m: float = Field(0.5, gt=0, le=100,
                                 description="|y1| band of the steady trigger (m), up to 100")
    steady_angle_deg: float = Field(5.0, gt=0, le=90, description="|beta - phi| band (deg), "
                                                                  "up to 90")
    end: Literal["stop", "circle", "reverse", "loop"] = "circle"
    legs: int = Field(1, ge=0, le=100_000,
                      description="path traversals for reverse/loop (0: no limit)")
    final: Literal["stop", "circle"] = Field("circle", description="after the last leg")
    circle_yaw_rate_deg_s: float = Field(6.0, ge=-90, le=90,
                                         description="safety manoeuvre yaw rate (deg/s), -90 "
                                                     "to 90")
    circle_speed: float = Field(0.6, gt=0, le=3, description="safety manoeuvre surge (m/s), "
                                                             "up to 3")

    @model_validator(mode="after")
    def _legs(self):
        if self.legs != 1 and self.end in ("stop", "circle"):
            raise ValueError(f"legs = {self.legs} needs end = 'reverse' or 'loop'")
        return self


class SimulationSection(_Section):
    """``[simulation]``: integration settings. A run records every step and holds the
    whole record in memory: ``duration / dt + 1`` rows, at most 2,000,000."""

    duration: float = Field(300.0, gt=0, le=86400, description="s, up to 86400 (a day)")
    dt: float = Field(0.1, ge=1e-4, le=1.0, description="integration step (s), 1e-4 to 1")
    seed: int = Field(1, ge=0, le=2**63 - 1, description="seed of the sensor noise")

    @model_validator(mode="after")
    def _record_size(self):
        if self.duration < self.dt:
            raise _refuse(f"duration ({self.duration:g} s) must be at least one step dt "
                          f"({self.dt:g} s)")
        rows = round(self.duration / self.dt) + 1
        if rows > MAX_RECORD_ROWS:
            raise _refuse(
                f"duration / dt = {self.duration:g} s / {self.dt:g} s gives {rows:,} rows, "
                f"more than the {MAX_RECORD_ROWS:,} a run may record (the whole record is "
                f"held in memory, {rows * len(COLUMNS) * 8 / 1e9:,.1f} GB here; "
                "--every and Parquet thin only the file written): shorten duration or "
                "enlarge dt")
        return self


class GeoSection(_Section):
    """``[geo]``: where the local frame lies on the earth.

    ``origin`` is the geodetic position (WGS84 latitude and longitude, deg) of the local
    NED origin ``x = y = 0``. With an origin, a run's outputs carry latitude and longitude
    and its track can be exported (GeoJSON, GPX), and a ``[path] kind = "file"`` without
    an ``origin`` of its own is placed about this one. Unset (the default), the outputs
    stay in local metres; a ``[path] kind = "file"`` with an ``origin`` then sets it.
    """

    origin: LatLon | None = Field(None, description="[lat, lon] of the local NED origin (deg)")


class EnvironmentSection(_Section):
    """``[environment]``: wind on the hull as the surge and yaw accelerations it adds to the
    manoeuvring model, steady plus first-order Gauss-Markov gusts
    (:mod:`usvgnc.sim.disturbance`); all zero (the default): no wind. For Charlie (300 kg,
    2.4 m) 0.01 m/s^2 of surge is about 3 N of drag and 1 deg/s^2 of yaw the moment that
    turns it at 1-2 deg/s against its yaw damping."""

    wind_surge_m_s2: float = Field(0.0, ge=-0.2, le=0.2,
                                   description="steady surge acceleration of the wind "
                                               "(m/s^2; negative: drag), -0.2 to 0.2")
    wind_yaw_deg_s2: float = Field(0.0, ge=-5, le=5,
                                   description="steady yaw acceleration of the wind moment "
                                               "(deg/s^2, positive to starboard), -5 to 5")
    gust_surge_sigma_m_s2: float = Field(0.0, ge=0, le=0.2,
                                         description="surge gust standard deviation (m/s^2),"
                                                     " 0 to 0.2")
    gust_yaw_sigma_deg_s2: float = Field(0.0, ge=0, le=5,
                                         description="yaw gust standard deviation "
                                                     "(deg/s^2), 0 to 5")
    gust_tau_s: float = Field(10.0, ge=0.5, le=600,
                              description="gust correlation time (s), 0.5 to 600")


class Scenario(_Section):
    """A whole scenario file."""

    vehicle: VehicleSection = VehicleSection()
    initial: InitialSection = InitialSection()
    current: CurrentSection = CurrentSection()
    environment: EnvironmentSection = EnvironmentSection()
    path: PathSection
    guidance: GuidanceSection = GuidanceSection()
    speed: SpeedSection = SpeedSection()
    control: ControlSection = ControlSection()
    navigation: NavigationSection = NavigationSection()
    mission: MissionSection = MissionSection()
    simulation: SimulationSection = SimulationSection()
    geo: GeoSection = GeoSection()

    @model_validator(mode="before")
    @classmethod
    def _geo_origin_places_path_files(cls, data):
        geo, path = (data.get(k) if isinstance(data, dict) else None for k in ("geo", "path"))
        if (isinstance(geo, dict) and geo.get("origin") is not None and isinstance(path, dict)
                and path.get("kind") == "file" and path.get("origin") is None):
            return {**data, "path": {**path, "origin": geo["origin"]}}
        return data

    @model_validator(mode="after")
    def _one_origin(self):
        own = getattr(self.path, "origin", None) if self.path.kind == "file" else None
        if self.geo.origin is not None and own is not None and \
                tuple(own) != tuple(self.geo.origin):
            raise ValueError(f"geo.origin {list(self.geo.origin)} differs from path.origin "
                             f"{list(own)}: give the origin once")
        return self

    @property
    def geodetic_origin(self) -> tuple[float, float] | None:
        """``(lat_deg, lon_deg)`` of the local origin: ``[geo] origin``, else the
        ``origin`` of a ``[path] kind = "file"``; None when the scenario has neither."""
        if self.geo.origin is not None:
            return tuple(self.geo.origin)
        own = getattr(self.path, "origin", None) if self.path.kind == "file" else None
        return None if own is None else tuple(own)

    @model_validator(mode="after")
    def _inversion_on_a_line(self):
        if self.mission.kind == "line_inversion" and self.path.kind != "line":
            raise ValueError("mission.kind = 'line_inversion' needs path.kind = 'line'")
        return self

    @model_validator(mode="after")
    def _rates(self):
        ratio = 1.0 / (self.guidance.rate_hz * self.simulation.dt)
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(
                f"guidance.rate_hz = {self.guidance.rate_hz} must divide 1/simulation.dt "
                f"= {1.0 / self.simulation.dt:g} Hz")
        return self


def _format_error(source: str, exc: ValidationError, prefix: tuple = ()) -> str:
    _err, parts, msg = first_error(exc, prefix)
    # Drop pydantic's union tags (e.g. 'line') from paths like path.line.points.
    if len(parts) >= 2 and parts[0] == "path" and parts[1] in _PATH_KINDS:
        parts.pop(1)
    return one_line(source, parts, msg)


_PATH_KINDS = ("line", "points", "polyline", "spline", "arc", "bell", "file")


def parse_scenario(data: dict, source: str = "<scenario>", model: type = Scenario) -> Scenario:
    """Validate a scenario mapping; raise :class:`ConfigError` with one line on error.

    ``model``: :class:`Scenario` or a subclass of it (the Python API's, whose path is an
    object built in Python). After each key's type and range, the keys are checked
    against each other (:func:`check_scenario`).
    """
    source = clean(source, 500)
    deep = nesting_depth(data)
    if deep is not None:
        raise ConfigError(one_line(source, deep, f"nested deeper than {MAX_NESTING} levels"))
    try:
        sc = model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format_error(source, exc)) from None
    try:
        sc.vehicle.plant_params()
    except ValidationError as exc:
        raise ConfigError(_format_error(source, exc, ("vehicle", "params"))) from None
    problem = check_scenario(sc)
    if problem is not None:
        key, msg = problem
        raise ConfigError(one_line(source, key.split("."), msg))
    return sc


def check_scenario(sc: Scenario) -> tuple[str, str] | None:
    """The first disagreement between the keys of a validated scenario, as ``(dotted key,
    problem)``; None when they agree. See the module docstring for what is checked."""
    plant = PLANTS[sc.vehicle.model]
    overrides = plant.overrides.model_validate(sc.vehicle.params)
    vp = overrides.apply(plant.defaults, sc.vehicle.sway)
    check = getattr(overrides, "check", None)
    problem = check(vp) if check is not None else None
    if problem is not None:
        return f"vehicle.params.{problem[0]}", problem[1]
    top_speed = getattr(overrides, "top_speed", None)
    top = top_speed(vp) if top_speed is not None else math.inf
    for check in (_current_problem, _step_problem, _delay_problem, _tracking_problem,
                  _loop_problem):
        problem = check(sc, vp, top)
        if problem is not None:
            return problem
    return None


def _current_problem(sc: Scenario, vp, top: float):
    c = sc.current
    speed = math.hypot(c.north, c.east) + 3.0 * math.sqrt(2.0) * c.sigma_m_s
    surge = min(sc.speed.u_bar, top)
    if speed > 0.0 and speed >= surge:
        key = "current.north" if abs(c.north) >= abs(c.east) else "current.east"
        if c.sigma_m_s > 0.0:
            key = "current.sigma_m_s"
        return key, (f"a current of {speed:.3g} m/s is not slower than the surge the "
                     f"vehicle is commanded, {surge:.3g} m/s (speed.u_bar = "
                     f"{sc.speed.u_bar:g} m/s, top speed of {sc.vehicle.model} {top:.3g} m/s): "
                     "it could not make headway against it")
    return None


def _step_problem(sc: Scenario, vp, top: float):
    dt = sc.simulation.dt
    spec = CONTROLLERS.get(sc.vehicle.model)
    if spec is not None:
        design = sc.control.design(spec.design)
        for name in ("omega_u", "omega_r"):
            omega = getattr(design, name)
            if omega * dt > LOOP_STEP:
                key = f"control.{name}" if getattr(sc.control, name) is not None else \
                    "simulation.dt"
                return key, (f"{name} x dt = {omega:g} rad/s x {dt:g} s = {omega * dt:.3g} "
                             f"exceeds {LOOP_STEP:g}: the discrete loop cannot hold its "
                             f"design; use dt <= {LOOP_STEP / omega:.3g} s or a lower {name}")
    overrides = PLANTS[sc.vehicle.model].overrides
    max_yaw_rate = getattr(overrides, "max_yaw_rate", None)
    r = max_yaw_rate(vp) if max_yaw_rate is not None else math.inf
    if not math.isfinite(r):
        r = math.radians(90.0)
    u = max(top if math.isfinite(top) else 3.0, sc.initial.u)
    rate = max(abs(surge_acceleration_du(vp.model, u)), abs(yaw_acceleration_dr(vp.model, r)))
    if rate * dt > RK4_STABLE_STEP:
        return "simulation.dt", (
            f"{sc.vehicle.model}'s fastest mode decays at {rate:.3g} 1/s (surge at "
            f"{u:.3g} m/s, yaw at its full-turn rate {math.degrees(r):.3g} deg/s): dt = "
            f"{dt:g} s is too long for RK4 (rate x dt <= {RK4_STABLE_STEP:g}); use dt <= "
            f"{RK4_STABLE_STEP / rate:.3g} s")
    if sc.navigation.mode == "ekf":
        return _filter_problem(sc, vp, u, r)
    return None


def _delay_problem(sc: Scenario, vp, top: float):
    """A transport delay is a whole number of steps ``dt``, at most the delay line's
    (``DELAY_SLOTS - 1`` steps, :mod:`usvgnc.sim.kernel`)."""
    delay = sc.control.delay_s
    if delay <= 0.0:
        return None
    dt = sc.simulation.dt
    steps = delay / dt
    key = "control.delay_s"
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        return key, (f"delay_s = {delay:g} s is not a whole number of steps dt = {dt:g} s "
                     f"({steps:.4g} steps): the command delay line shifts by whole steps")
    if round(steps) > DELAY_SLOTS - 1:
        return key, (f"delay_s = {delay:g} s is {round(steps)} steps of dt = {dt:g} s, more "
                     f"than the {DELAY_SLOTS - 1} the delay line holds; use dt >= "
                     f"{delay / (DELAY_SLOTS - 1):.3g} s or a shorter delay")
    return None


def _filter_problem(sc: Scenario, vp, u: float, r: float):
    """The EKF propagates its covariance with ``Phi = I + A h + A^2 h^2 / 2`` over sub-steps
    ``h <= max_predict_dt``: ``lambda h`` of the stiffest mode must stay below
    :data:`FILTER_STEP`, ``lambda`` at the largest surge and at the full-turn yaw rate plus
    three gyro standard deviations (the estimate's spread)."""
    dt = sc.simulation.dt
    h = dt / max(1, math.ceil(dt / _MAX_PREDICT_DT - 1e-9))
    r_est = r + 3.0 * math.radians(sc.navigation.gyro_sigma_deg_s)
    rate = max(abs(surge_acceleration_du(vp.model, u)),
               abs(yaw_acceleration_dr(vp.model, r_est)))
    if rate * h > FILTER_STEP:
        return "simulation.dt", (
            f"the EKF's covariance step h = {h:.3g} s is too long for the {rate:.3g} 1/s of "
            f"{sc.vehicle.model}'s fastest mode (surge at {u:.3g} m/s, yaw at "
            f"{math.degrees(r_est):.3g} deg/s, the full-turn rate plus three gyro sigmas): "
            f"rate x h <= {FILTER_STEP:g}; use dt <= {FILTER_STEP / rate:.3g} s")
    return None


_MAX_PREDICT_DT = inspect.signature(ekf_params_from_vehicle).parameters["max_predict_dt"].default


def _tracking_problem(sc: Scenario, vp, top: float):
    g = sc.guidance
    period = 1.0 / g.rate_hz
    section = g.law_section()
    prefix = "guidance" if LAWS[g.law].top_level else f"guidance.{g.law}"
    for name in ("k2", "k_s"):
        gain = getattr(section, name, None)
        if gain is not None and gain * period > TRACKING_STEP:
            return f"{prefix}.{name}", (
                f"{name} x guidance period = {gain:g} 1/s x {period:g} s = "
                f"{gain * period:.3g} exceeds {TRACKING_STEP:g}: the path point would "
                f"overshoot at each update; lower {name} or raise guidance.rate_hz")
    return None


def _loop_problem(sc: Scenario, vp, top: float):
    if open_loop_problem(sc.mission, path_is_closed(sc.path)) is not None:
        return "mission.end", _OPEN_LOOP
    return None


def open_loop_problem(mission, closed: bool | None) -> str | None:
    """Why ``mission`` cannot run on a path that is ``closed`` (None when it can, or when
    ``closed`` is not known yet): ``end = "loop"`` for more than one traversal needs a
    closed path. On an open one the restart puts the path point back at the start, and
    the virtual target of eq. 9 (``s' = U cos(beta) + k2 s1``) races it straight back to
    the vehicle at the path's end at ``k2 s1``: tens of m/s and a "distance along the
    path" never travelled, not a second traversal."""
    looping = (getattr(mission, "kind", "path") == "path" and mission.end == "loop"
               and mission.legs != 1)
    return _OPEN_LOOP if looping and closed is False else None


_OPEN_LOOP = ("end = 'loop' on an open path would restart it at its start, with a jump of "
              "the path point that the guidance races back to the vehicle: close the path "
              "(last point = first) or use end = 'reverse'")


def path_is_closed(p) -> bool | None:
    """Whether the path of a ``[path]`` section ends where it starts (as
    :attr:`~usvgnc.paths.core.Path.closed`); None for a file, known only once read."""
    if p.kind in ("line", "bell"):
        return False
    if p.kind == "arc":
        turns = abs(p.sweep_deg) / 360.0
        return round(turns) >= 1 and abs(turns - round(turns)) * 2 * math.pi * p.radius < 1e-6
    if p.kind in ("points", "polyline", "spline"):
        (x0, y0), (x1, y1) = p.points[0], p.points[-1]
        return math.hypot(x1 - x0, y1 - y0) < 1e-6 * max(1.0, _chord_length(p.points))
    closed = getattr(p, "closed", None)
    return None if closed is None else bool(closed)


def read_toml(file: str | FsPath, what: str = "") -> dict:
    """Parse a TOML file; any failure is one :class:`ConfigError` line naming the file.

    ``what`` names the kind of file in the messages (e.g. "base scenario"). The file must
    be a regular file of at most 50 MiB (:func:`~usvgnc._validation.read_text_file`) whose
    tables and arrays nest at most 32 deep.
    """
    name = clean(str(file), 500)
    kind = f"{what} file" if what else "file"
    try:
        text = read_text_file(file)
    except FileNotFoundError:
        raise ConfigError(f"{name}: {kind} not found") from None
    except UnreadableFileError as exc:
        raise ConfigError(f"{name}: cannot read {kind}: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(clean(f"{name}: invalid TOML: {exc}")) from None
    except RecursionError:
        raise ConfigError(f"{name}: invalid TOML: nested deeper than {MAX_NESTING} "
                          "levels") from None
    deep = nesting_depth(data)
    if deep is not None:
        raise ConfigError(one_line(name, deep, f"nested deeper than {MAX_NESTING} levels"))
    return data


def load_scenario(file: str | FsPath) -> Scenario:
    """Read and validate a TOML scenario file."""
    return parse_scenario(read_toml(file), str(file))


def build_path(section, base_dir: FsPath | None = None, source: str = "<scenario>",
               mission=None) -> Path:
    """Build the :class:`Path` of a ``[path]`` section (files relative to ``base_dir``).

    ``mission``: the scenario's ``[mission]``; given, a path file that turns out open is
    refused for ``end = "loop"`` (:func:`open_loop_problem`; the other kinds are checked
    when the scenario is parsed).
    """
    source = clean(source, 500)
    try:
        path = _build_path(section, base_dir)
    except PathError as exc:
        raise ConfigError(clean(f"{source}: path: {_strip_prefix(str(exc))}")) from None
    problem = None if mission is None else open_loop_problem(mission, path.closed)
    if problem is not None:
        raise ConfigError(f"{source}: mission.end: {problem}")
    return path


def _strip_prefix(msg: str) -> str:
    return msg[len("path: "):] if msg.startswith("path: ") else msg


def _build_path(p, base_dir: FsPath | None) -> Path:
    if p.kind == "line":
        return builders.line(p.points[0], p.points[1])
    if p.kind == "points":
        return Path.from_points(p.points)
    if p.kind == "polyline":
        return builders.polyline(p.points, p.turn_radius)
    if p.kind == "spline":
        return builders.spline(p.points)
    if p.kind == "arc":
        return builders.arc(p.center, p.radius, math.radians(p.start_deg),
                            math.radians(p.sweep_deg))
    if p.kind == "bell":
        return builders.bell(p.variant, origin=p.origin, heading_rad=math.radians(p.heading_deg))
    file = FsPath(p.file)
    if not file.is_absolute() and base_dir is not None:
        file = base_dir / file
    return load_path_file(file, origin=p.origin, turn_radius_m=p.turn_radius,
                          as_waypoints=p.as_waypoints)
