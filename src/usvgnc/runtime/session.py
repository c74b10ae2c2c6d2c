"""One ``usvgnc run`` session from its configuration file: the link, the navigation source,
the log and the supervisor opened, the loop run, everything closed on every way out."""

from __future__ import annotations

import contextlib
from pathlib import Path as FsPath

from usvgnc.runtime.config import load_run_config
from usvgnc.runtime.loop import NmeaNavigation, RunSummary, Runtime

__all__ = ["LOG_FLUSH_S", "log_path", "nmea_filter_params", "nmea_navigation", "run_session"]

LOG_FLUSH_S = 0.5
"""The run's log reaches the disk this often (s): a crash loses at most about this much,
well inside the second the log contract promises."""


def log_path(cfg, base_dir: FsPath) -> FsPath | None:
    """The MCAP log file of a run (``[log] mcap``, relative to the configuration's folder)."""
    if cfg.log.mcap is None:
        return None
    file = FsPath(cfg.log.mcap)
    return file if file.is_absolute() else base_dir / file


def _nmea_factory(cfg, stack: contextlib.ExitStack):
    """``origin -> NavigationSource`` for ``[nmea]``, or None without it."""
    if cfg.nmea is None:
        return None

    def make(origin):
        source = nmea_navigation(cfg, origin)
        stack.callback(source.close)
        return source

    return make


def nmea_navigation(cfg, origin: tuple[float, float]) -> NmeaNavigation:
    """The ``[nmea]`` source of a run: its reader started, the EKF of
    :func:`nmea_filter_params`, about ``origin``."""
    from usvgnc.runtime.nmea import NmeaNavigator, NmeaReader

    reader = NmeaReader(cfg.nmea.url)
    reader.start()
    navigator = NmeaNavigator(cfg.vehicle.plant_params(), reader, origin=origin,
                              ekf_params=nmea_filter_params(cfg))
    return NmeaNavigation(navigator, reader)


def nmea_filter_params(cfg):
    """The EKF of a run's ``[nmea]`` navigation: the run's ``[vehicle]`` model, the noise
    levels and GPS latency of ``[navigation]`` and the tuning of ``[navigation.filter]``
    (as in simulation, so a filter tuned there is pasted as it is), with the prior surge
    deviation :data:`~usvgnc.runtime.nmea.NMEA_P0_U`."""
    from usvgnc.navigation.ekf import ekf_params_from_vehicle
    from usvgnc.runtime.nmea import NMEA_P0_U
    from usvgnc.sim.simulate import filter_options, sensor_params

    return ekf_params_from_vehicle(cfg.vehicle.plant_params(), sensor_params(cfg.navigation),
                                   p0_u=NMEA_P0_U, **filter_options(cfg.navigation))


def run_session(config_file: str | FsPath, *, on_update=None, on_start=None) -> RunSummary:
    """Run the configuration in ``config_file`` until its mission ends (see
    :class:`~usvgnc.runtime.loop.Runtime`).

    ``on_start(runtime)`` is called once the link is open (before the first heartbeat), and
    ``on_update(runtime)`` after each period. Raises :class:`~usvgnc.errors.ConfigError`
    on a bad configuration, :class:`~usvgnc.runtime.vehicle.LinkError` when the vehicle
    does not answer; ``KeyboardInterrupt`` passes through after HOLD was asked for and the
    log closed.
    """
    from usvgnc.runtime.vehicle import MavlinkVehicle

    config_file = FsPath(config_file)
    cfg = load_run_config(config_file)
    base_dir = config_file.parent
    text = config_file.read_text(encoding="utf-8")
    with contextlib.ExitStack() as stack:
        log = None
        file = log_path(cfg, base_dir)
        if file is not None:
            from usvgnc.runtime.log import LogWriter

            log = stack.enter_context(LogWriter(file, flush_s=LOG_FLUSH_S))
        supervisor = None
        if cfg.supervise is not None:
            from usvgnc.runtime.supervise import SupervisorLink

            supervisor = SupervisorLink(cfg.supervise.url, cfg.supervise.token)
            stack.callback(supervisor.close)
        link = cfg.link
        vehicle = stack.enter_context(MavlinkVehicle(
            link.mavlink, system_id=link.system_id, component_id=link.component_id,
            target_system=link.target_system, what=f"{config_file}: link.mavlink"))
        runtime = Runtime(cfg, vehicle, base_dir=base_dir, source=str(config_file),
                          nav_factory=_nmea_factory(cfg, stack), log=log,
                          supervisor=supervisor, on_update=on_update, config_text=text)
        if on_start is not None:
            on_start(runtime)
        return runtime.run()
