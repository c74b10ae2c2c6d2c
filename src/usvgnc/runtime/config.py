"""``usvgnc run`` configuration files (TOML), validated like scenario files.

The guidance tables are the scenario file's: ``[guidance]``, ``[speed]``, ``[control]``
(its ``yaw_rate_limit_deg_s`` bounds the yaw-rate target sent), ``[vehicle]`` and
``[navigation]`` (the model and filter of the NMEA-fed EKF), and the path-end keys of
``[mission]``. The rest is the runtime's own::

    [link]
    mavlink = "udpin:0.0.0.0:14550"   # the autopilot (or usvgnc sitl), a pymavlink URL

    [mission]
    file = "mission.waypoints"        # .waypoints, .plan, .gpx, .geojson, .csv
    # source = "vehicle"              # or the mission stored on the autopilot
    turn_radius_m = 10.0
    end = "stop"

    [runtime]
    rate_hz = 10.0
    take_control = false              # true: switch the autopilot to GUIDED at start
    nav_timeout_s = 2.0

    [log]
    mcap = "run.mcap"                 # relative to the configuration file's folder

    [nmea]                            # optional: position and heading from NMEA 0183
    url = "udpin:0.0.0.0:10110"

    [supervise]                       # optional: publish to a usvgnc serve page
    url = "ws://127.0.0.1:8000/ws/runtime"
    token = "..."

Errors are one :class:`~usvgnc.errors.ConfigError` line naming the file and dotted key.
"""

from __future__ import annotations

from pathlib import Path as FsPath
from typing import Literal

from pydantic import BaseModel, Field, ValidationError, model_validator

from usvgnc._validation import STRICT, first_error, one_line
from usvgnc.errors import ConfigError
from usvgnc.sim.scenario import (
    ControlSection,
    GeoSection,
    GuidanceSection,
    NavigationSection,
    SpeedSection,
    VehicleSection,
    read_toml,
)

__all__ = ["SIMULATION_ONLY", "RunConfig", "load_run_config", "parse_run_config",
           "simulation_only_keys"]


class _Section(BaseModel):
    model_config = STRICT  # unknown keys, non-finite numbers and coerced strings refused


class LinkSection(_Section):
    """``[link]``: the MAVLink connection to the autopilot."""

    mavlink: str = Field("udpin:0.0.0.0:14550", min_length=1,
                         description="pymavlink connection string of the autopilot")
    heartbeat_wait_s: float = Field(30.0, gt=0, le=3600,
                                    description="wait this long for the first heartbeat (s)")
    link_timeout_s: float = Field(3.0, gt=0, le=60,
                                  description="no heartbeat for this long: link lost (s)")
    system_id: int = Field(254, ge=1, le=255, description="our MAVLink system id")
    component_id: int = Field(191, ge=1, le=255,
                              description="our component id (191: onboard computer)")
    target_system: int = Field(0, ge=0, le=255,
                               description="the vehicle's system id (0: the first heard)")


class RunMissionSection(_Section):
    """``[mission]``: where the mission comes from and what happens at its end."""

    file: str | None = Field(None, min_length=1, max_length=4096,
                             description="mission or path file")
    source: Literal["file", "vehicle"] | None = Field(
        None, description="file (default when file is set) or vehicle (download it)")
    turn_radius_m: float = Field(10.0, gt=0, le=1000, description="corner radius (m)")
    as_waypoints: bool | None = Field(
        None, description="the file's points are waypoints (true) or samples (false)")
    download_timeout_s: float = Field(10.0, gt=0, le=120,
                                      description="mission download time limit (s)")
    end: Literal["stop", "circle", "reverse", "loop"] = "stop"
    legs: int = Field(1, ge=0, le=100_000,
                      description="path traversals for reverse/loop (0: no limit)")
    final: Literal["stop", "circle"] = Field("stop", description="after the last leg")
    circle_yaw_rate_deg_s: float = Field(6.0, ge=-30, le=30,
                                         description="safety manoeuvre yaw rate")
    circle_speed: float = Field(0.6, gt=0, le=5, description="safety manoeuvre surge (m/s)")

    @model_validator(mode="after")
    def _one_source(self):
        source = self.resolved_source
        if source == "file" and self.file is None:
            raise ValueError("give file = \"...\" or source = \"vehicle\"")
        if source == "vehicle" and self.file is not None:
            raise ValueError("source = \"vehicle\" takes no file")
        if self.legs != 1 and self.end in ("stop", "circle"):
            raise ValueError(f"legs = {self.legs} needs end = 'reverse' or 'loop'")
        return self

    @property
    def resolved_source(self) -> str:
        """``"file"`` or ``"vehicle"``."""
        return self.source or "file"


class RuntimeSection(_Section):
    """``[runtime]``: the real-time loop."""

    rate_hz: float = Field(10.0, gt=0, le=200, description="guidance rate (Hz)")
    take_control: bool = Field(False, description="switch the autopilot to GUIDED at start")
    duration_s: float | None = Field(None, gt=0, le=1e7, description="stop after this long (s), "
                                     "counted from the first period")
    nav_timeout_s: float = Field(2.0, gt=0, le=60,
                                 description="no position for this long: failsafe (s)")
    live: bool = Field(True, description="show the live status table on the terminal")
    time_scale: float = Field(
        1.0, ge=1, le=100, description="vehicle seconds per wall-clock second: 1 on a boat; "
                                       "a usvgnc sitl --speedup K runs with K")


class LogSection(_Section):
    """``[log]``: the MCAP log of the run."""

    mcap: str | None = Field(None, min_length=1, max_length=4096,
                             description="log file (relative to the config's folder)")


class NmeaSection(_Section):
    """``[nmea]``: NMEA 0183 position and heading instead of the autopilot's."""

    url: str = Field(min_length=1, description="udpin:HOST:PORT, tcp:HOST:PORT, "
                                               "serial:DEVICE[:BAUD] or file:PATH")


class SuperviseSection(_Section):
    """``[supervise]``: publish the run to a ``usvgnc serve`` page and take its commands."""

    url: str = Field(min_length=1, description="ws://HOST:PORT/ws/runtime")
    token: str = Field(min_length=1, description="the server's session token")


class RunConfig(_Section):
    """A whole ``usvgnc run`` configuration file."""

    link: LinkSection = LinkSection()
    mission: RunMissionSection
    geo: GeoSection = GeoSection()
    guidance: GuidanceSection = GuidanceSection()
    speed: SpeedSection = SpeedSection()
    control: ControlSection = ControlSection()
    vehicle: VehicleSection = VehicleSection()
    navigation: NavigationSection = NavigationSection(mode="ekf")
    runtime: RuntimeSection = RuntimeSection()
    log: LogSection = LogSection()
    nmea: NmeaSection | None = None
    supervise: SuperviseSection | None = None


SIMULATION_ONLY = {
    "control": ("omega_u", "zeta_u", "omega_r", "zeta_r", "delay_s"),
    "navigation": ("gps_outage", "gps_outlier_prob", "gps_outlier_m", "compass_bias_deg",
                   "compass_tau_s"),
}
"""Keys of the pasted scenario tables that only shape a simulated loop: the dynamic
controllers' poles and the transport delay (on a real boat the autopilot runs its own speed
and turn-rate controllers, over the link it has), and the simulated sensor faults and
compass lag."""


def simulation_only_keys(cfg: RunConfig) -> list[str]:
    """The dotted :data:`SIMULATION_ONLY` keys that ``cfg``'s file sets (they have no effect
    on a real run), in file-table order."""
    return [f"{table}.{key}" for table, keys in SIMULATION_ONLY.items()
            for key in keys if key in getattr(cfg, table).model_fields_set]


def parse_run_config(data: dict, source: str = "<run config>") -> RunConfig:
    """Validate a run configuration mapping; one :class:`ConfigError` line on error."""
    guidance = data.get("guidance")
    if isinstance(guidance, dict) and "rate_hz" in guidance:
        raise ConfigError(f"{source}: guidance.rate_hz: set the loop rate as runtime.rate_hz")
    try:
        cfg = RunConfig.model_validate(data)
    except ValidationError as exc:
        _err, parts, msg = first_error(exc)
        raise ConfigError(one_line(source, parts, msg)) from None
    try:
        cfg.vehicle.plant_params()
    except ValidationError as exc:
        _err, parts, msg = first_error(exc, ("vehicle", "params"))
        raise ConfigError(one_line(source, parts, msg)) from None
    if cfg.nmea is not None:
        from usvgnc.runtime.nmea import parse_nmea_url

        try:
            parse_nmea_url(cfg.nmea.url)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None
    return cfg


def load_run_config(file: str | FsPath) -> RunConfig:
    """Read and validate a run configuration file."""
    return parse_run_config(read_toml(file, "run configuration"), str(file))
