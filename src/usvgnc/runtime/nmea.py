"""NMEA 0183 as the navigation source of ``usvgnc run``: sentence input and the EKF it feeds.

``[nmea] url = "udpin:0.0.0.0:10110"`` replaces the autopilot's telemetry by a GPS and a
compass that talk NMEA 0183. Two parts:

:class:`NmeaReader`
    Reads lines from a UDP socket (``udpin:HOST:PORT``), a TCP server (``tcp:HOST:PORT``,
    as a client), a serial port (``serial:DEVICE[:BAUD]`` or a bare device path, baud
    4800 by default) or a file (``file:PATH``, for replay and tests), on a background
    thread, stamps each line with the reader's clock (``time.monotonic``) on arrival,
    parses it (:class:`NmeaParser`, with :mod:`pynmea2`) and queues the fixes;
    :meth:`NmeaReader.poll` hands them over and never blocks longer than its timeout.
:class:`NmeaNavigator`
    Feeds the project's EKF (:mod:`usvgnc.navigation.ekf`, position, heading, surge, yaw
    rate and sea current) with the position fixes, mapped to the local NED plane about
    the run's origin, and the compass headings, in arrival order, and predicts to the
    caller's time at each :meth:`NmeaNavigator.solution` call.

Sentences (any talker: GP, GN, GL, HE, II, ...): GGA (position, fix quality > 0), RMC
(position when status A, speed and course over ground), VTG (course and speed over
ground), HDT (true heading) and HDG (magnetic heading; true = magnetic + deviation +
variation, east positive; ``magnetic_variation_deg`` stands in for a missing variation).
Every line falls in exactly one category of :data:`LINE_CATEGORIES`, counted by the
parser: ``accepted``; ``empty``; ``garbage`` (not NMEA: no ``$``/``!``, non-printable or
non-ASCII bytes, a malformed header, a checksum that is not two hex digits, or what
:mod:`pynmea2` cannot parse); ``checksum`` (mismatch); ``truncated`` (no ``*hh``
checksum, a cut checksum, or fewer fields than the sentence type has); ``ignored``
(well-formed NMEA of a type not used here, e.g. GSV, GSA, AIS, proprietary ``$P...``:
not an error); ``invalid`` (a no-fix or unusable content: GGA quality 0, RMC status V,
a VTG or RMC mode N, an empty, non-finite or out-of-range value). Bad lines are skipped;
the reader never raises on what it receives and never stops on it.

The EKF's process model and the actuators
-----------------------------------------
The filter's process model (eqs. 1, 5, 6) is driven by the actuators ``(n, delta)``
(Charlie; the propeller pair for the Otter), which a boat that only speaks NMEA does not
report. The navigator takes the references the runtime commands, ``u_ref`` and ``r_ref``
(:meth:`NmeaNavigator.set_references`), and drives the model with the *steady-state*
actuators of those references: the pair ``(a, b)`` for which the plant's manoeuvring
model has ``u' = 0`` at ``u = u_ref`` and ``r' = 0`` at ``r = r_ref`` (eqs. 5 and 6 for
Charlie: ``n^2 (1 + k_nndd delta^2) = -(k_u u + k_uu u^2)`` and ``n^2 delta = -(k_r r +
k_rr r|r| + k_n n^2)``), solved numerically on the plant's own model functions
(:func:`steady_actuators`, any registered plant), then passed through the plant's
actuator limits and dynamics (:func:`~usvgnc.vehicles.plant.plant_actuate`). The filter
thereby assumes only what any working autopilot achieves, that the boat settles at the
references, and it lets the hull's own dynamics (eq. 5's time constant, about 4 s on
Charlie) set how fast; the GPS and compass correct the rest.

The other option, running the plant's dynamic controllers (:mod:`usvgnc.control`) on the
filter's own estimate, was rejected: the autopilot's inner loops are ArduPilot's, not
ours, so their gains would be a claim the filter cannot check, and their integrators,
fed by the estimate they help predict, would wind up whenever the measured ground
velocity departs from the references (for instance because the autopilot tracks speed
over ground, not through the water) and force the model to the references ever harder,
pushing that mismatch into the current estimate.

When nothing is commanded (``set_references(None)``: the operator drives, or the boat
holds), the filter claims nothing about what drives the boat: a constant-velocity model.
The surge is held by the steady-state actuators of the *estimated* surge (with ``r = 0``;
solved again when the estimate moves), so that ``u`` is a random walk, and the yaw rate
is the filter's random walk (``yaw_model=False``: eq. 6 cannot hold a yaw rate at the
low speeds where a standing Charlie has no rudder authority); both with process noise
:data:`HOLD_Q_U`, :data:`HOLD_Q_R`, an unknown operator's rather than a model's.

Time
----
Fixes are applied in the order of their arrival stamps, at those stamps (the sentences'
UTC times are parsed and kept in :attr:`NmeaFix.utc_s`, but the receiver clock and the
reader's clock are not synchronised, so the filter uses arrival time). A fix stamped
after ``now_s`` waits until a call with a later ``now_s`` (a file replay with recorded
times thus plays at the caller's pace). The filter state stays at the newest applied
measurement; :meth:`NmeaNavigator.solution` predicts a copy to ``now_s``. References
given by :meth:`~NmeaNavigator.set_references` drive the predictions made after the call,
i.e. from the newest measurement on (at most one measurement interval early).

Speed and course over ground (RMC, VTG) are parsed and counted, but the filter has no
ground-velocity measurement (:mod:`usvgnc.navigation.ekf`): the newest speed over
ground only sets the initial surge. A GGA and an RMC of the same epoch (same UTC time)
carry the same position: only the
first is applied, the second counts as ``duplicate_position`` (applying both would count
one measurement twice). A magnetic HDG is not applied while a true HDT has arrived in
the last :data:`HDT_PREFERENCE_S` seconds.
"""

from __future__ import annotations

import collections
import heapq
import math
import re
import socket
import threading
import time
from collections.abc import Callable, Iterable
from decimal import Decimal
from typing import Any, NamedTuple

import pynmea2

from usvgnc.errors import ConfigError
from usvgnc.geo.angles import wrap_angle
from usvgnc.geo.geodesy import geodetic_to_ned, ned_to_geodetic
from usvgnc.guidance.types import NavSolution
from usvgnc.navigation.ekf import (
    IU,
    EkfParams,
    check_ekf_params,
    ekf_params_from_vehicle,
    ekf_predict,
    ekf_solution,
    ekf_update_compass,
    ekf_update_gps,
    initial_ekf_state,
)
from usvgnc.navigation.sensors import DEFAULT_SENSORS, SensorParams
from usvgnc.vehicles.plant import (
    PLANTS,
    plant_actuate,
    plant_inputs,
    surge_acceleration,
    yaw_acceleration,
)

__all__ = [
    "DEFAULT_BAUD",
    "HDT_PREFERENCE_S",
    "HOLD_Q_R",
    "HOLD_Q_U",
    "LINE_CATEGORIES",
    "NAVIGATOR_COUNTERS",
    "NMEA_P0_U",
    "READER_COUNTERS",
    "SENTENCE_TYPES",
    "NmeaFix",
    "NmeaNavigator",
    "NmeaParser",
    "NmeaReader",
    "NmeaSource",
    "classify_line",
    "nmea_checksum",
    "parse_nmea_url",
    "steady_actuators",
]

DEFAULT_BAUD = 4800
"""NMEA 0183's standard serial rate (bit/s)."""

SENTENCE_TYPES = ("GGA", "RMC", "VTG", "HDT", "HDG")
"""The sentence types used; any other well-formed sentence is ``ignored``."""

_MIN_FIELDS = {"GGA": 14, "RMC": 11, "VTG": 8, "HDT": 2, "HDG": 5}
"""Fields after the header in each type (NMEA 0183 v2.x); fewer is ``truncated``."""

LINE_CATEGORIES = ("accepted", "empty", "garbage", "checksum", "truncated", "ignored",
                   "invalid")
"""Every line lands in exactly one of these (module doc)."""

READER_COUNTERS = ("lines", *LINE_CATEGORIES, *(t.lower() for t in SENTENCE_TYPES),
                   "dropped", "io_errors", "connects")
"""Keys of :attr:`NmeaReader.counters`: ``lines`` (all lines, empty ones included), the
line categories (they sum to ``lines``), the accepted sentences by type (``gga``, ...),
``dropped`` (fixes lost because the queue was full), ``io_errors`` (socket, serial or
file errors, each followed by a reconnection attempt) and ``connects`` (sources opened
or reconnected)."""

NAVIGATOR_COUNTERS = ("positions", "positions_rejected", "duplicate_position", "headings",
                      "headings_rejected", "hdg_skipped", "velocities", "late", "resets")
"""Keys of :attr:`NmeaNavigator.counters`: position fixes applied to the filter and those
its gate rejected, same-epoch duplicates skipped, headings applied and rejected, HDG
skipped for a recent HDT, speed/course fixes seen, fixes that arrived stamped before the
filter's time (applied at that time), and filter re-initialisations after a silence."""

HDT_PREFERENCE_S = 2.0
"""A magnetic HDG is not applied within this many seconds (s) after a true HDT."""

NMEA_P0_U = 1.0
"""Prior standard deviation of the surge (m/s) when the filter starts."""

HOLD_Q_U = 1e-2
"""Surge random-walk density (m^2/s^3) while nothing is commanded: 0.1 m/s/sqrt(s), an
operator's throttle rather than eq. 5's model error."""

HOLD_Q_R = 1e-3
"""Yaw-rate random-walk density (rad^2/s^3) while nothing is commanded: 0.03 rad/s/sqrt(s),
a turn rate of a few deg/s taken up within a second or two."""

_HOLD_RESOLVE_M_S = 0.01
"""While nothing is commanded, the steady-state actuators are solved again when the
estimated surge has moved by more than this (m/s) since the last solve."""

KNOT_M_S = 1852.0 / 3600.0
"""One knot (m/s)."""

_MAX_LINE_BYTES = 1024
"""A stream (TCP, serial) line longer than this without a newline is ``garbage``."""

_PREFIX_RE = re.compile(rb"^\s*(\d+(?:\.\d*)?)[ \t]+(.*)$", re.DOTALL)


class NmeaFix(NamedTuple):
    """One accepted sentence's content (SI and radians; ``None`` where it has none).

    Attributes
    ----------
    t_s : float, s
        Arrival time on the reader's clock (``time.monotonic`` unless told otherwise).
    sentence : str
        ``"GGA"``, ``"RMC"``, ``"VTG"``, ``"HDT"`` or ``"HDG"``.
    talker : str
        The talker id (``"GP"``, ``"GN"``, ``"HE"``, ``"II"``, ...).
    utc_s : float or None, s
        UTC time of day in the sentence (seconds since midnight), if it carries one.
    lat_deg, lon_deg : float or None, deg
        Position (GGA, RMC).
    quality : int or None
        GGA fix quality (1 GPS, 2 DGPS, 4 RTK, ...; always > 0 here).
    psi : float or None, rad
        True heading, wrapped to (-pi, pi] (HDT, HDG).
    cog : float or None, rad
        Course over ground, true, wrapped (RMC, VTG).
    sog : float or None, m/s
        Speed over ground (RMC, VTG).
    """

    t_s: float
    sentence: str
    talker: str
    utc_s: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    quality: int | None = None
    psi: float | None = None
    cog: float | None = None
    sog: float | None = None


# --------------------------------------------------------------------------- parsing


def nmea_checksum(body: str) -> int:
    """XOR of the characters between ``$`` (or ``!``) and ``*``: the sentence checksum."""
    cs = 0
    for ch in body:
        cs ^= ord(ch)
    return cs


class _InvalidFixError(Exception):
    """Content of a well-formed sentence that is not a usable fix."""


def _finite(value: Any, what: str) -> float:
    if value is None or value == "":
        raise _InvalidFixError(f"{what} is empty")
    if not isinstance(value, (int, float, Decimal)):
        raise _InvalidFixError(f"{what} is not a number: {value!r}")
    try:
        v = float(value)
    except (ValueError, OverflowError):  # Decimal('sNaN') and the like
        raise _InvalidFixError(f"{what} is not a number: {value!r}") from None
    if not math.isfinite(v):
        raise _InvalidFixError(f"{what} is not finite")
    return v


def _optional_finite(value: Any, what: str) -> float | None:
    if value is None or value == "":
        return None
    return _finite(value, what)


def _utc_seconds(msg: Any) -> float | None:
    ts = getattr(msg, "timestamp", None)
    if ts is None or not hasattr(ts, "hour"):  # pynmea2 leaves an unparseable time a str
        return None
    return ts.hour * 3600.0 + ts.minute * 60.0 + ts.second + ts.microsecond * 1e-6


_DM_RE = {2: re.compile(r"(\d{1,2})(\d\d(?:\.\d*)?)"),
          3: re.compile(r"(\d{1,3})(\d\d(?:\.\d*)?)")}
"""``[d]dmm.mmmm`` latitude and ``[dd]dmm.mmmm`` longitude fields."""


def _position(msg: Any) -> tuple[float, float]:
    """Latitude, longitude (deg) of a GGA or RMC, each field checked (pynmea2 maps an
    empty field or direction to 0 deg)."""
    lat_field, lon_field = msg.lat, msg.lon
    if not lat_field or not lon_field:
        raise _InvalidFixError("empty position")
    if msg.lat_dir not in ("N", "S") or msg.lon_dir not in ("E", "W"):
        raise _InvalidFixError("position without a N/S or E/W direction")
    values = []
    for field, width, hemisphere in ((lat_field, 2, msg.lat_dir), (lon_field, 3,
                                                                   msg.lon_dir)):
        m = _DM_RE[width].fullmatch(field)
        if m is None:
            raise _InvalidFixError(f"malformed coordinate {field!r}")
        minutes = float(m.group(2))
        if minutes >= 60.0:
            raise _InvalidFixError(f"coordinate minutes >= 60 in {field!r}")
        value = int(m.group(1)) + minutes / 60.0
        values.append(-value if hemisphere in ("S", "W") else value)
    lat, lon = values
    if not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
        raise _InvalidFixError("position out of range")
    return lat, lon


def _direction_sign(value: Any, what: str) -> float:
    if value == "E":
        return 1.0
    if value == "W":
        return -1.0
    raise _InvalidFixError(f"{what} direction must be E or W, got {value!r}")


def _fix_from(msg: Any, kind: str, talker: str, t_s: float,
              magnetic_variation_deg: float | None) -> NmeaFix:
    utc = _utc_seconds(msg)
    if kind == "GGA":
        quality = msg.gps_qual
        if not isinstance(quality, int) or quality <= 0:
            raise _InvalidFixError("GGA without a fix (quality 0 or empty)")
        lat, lon = _position(msg)
        return NmeaFix(t_s, kind, talker, utc, lat, lon, quality=quality)
    if kind == "RMC":
        if msg.status != "A":
            raise _InvalidFixError(f"RMC status {msg.status!r} (not A)")
        if msg.mode_indicator == "N":
            raise _InvalidFixError("RMC mode N (not valid)")
        lat, lon = _position(msg)
        sog = _optional_finite(msg.spd_over_grnd, "RMC speed")
        cog = _optional_finite(msg.true_course, "RMC course")
        return NmeaFix(t_s, kind, talker, utc, lat, lon,
                       cog=None if cog is None else wrap_angle(math.radians(cog)),
                       sog=None if sog is None else sog * KNOT_M_S)
    if kind == "VTG":
        if msg.faa_mode == "N":
            raise _InvalidFixError("VTG mode N (not valid)")
        cog = _optional_finite(msg.true_track, "VTG true track")  # empty when standing
        knots = _optional_finite(msg.spd_over_grnd_kts, "VTG speed (kn)")
        if knots is not None:
            sog = knots * KNOT_M_S
        else:
            sog = _finite(msg.spd_over_grnd_kmph, "VTG speed") / 3.6
        if sog < 0.0:
            raise _InvalidFixError("negative VTG speed")
        return NmeaFix(t_s, kind, talker, utc,
                       cog=None if cog is None else wrap_angle(math.radians(cog)), sog=sog)
    if kind == "HDT":
        psi_deg = _finite(msg.heading, "HDT heading")
        return NmeaFix(t_s, kind, talker, utc, psi=wrap_angle(math.radians(psi_deg)))
    # HDG
    psi_deg = _finite(msg.heading, "HDG heading")
    deviation = _optional_finite(msg.deviation, "HDG deviation")
    if deviation is not None:
        psi_deg += _direction_sign(msg.dev_dir, "HDG deviation") * deviation
    variation = _optional_finite(msg.variation, "HDG variation")
    if variation is not None:
        psi_deg += _direction_sign(msg.var_dir, "HDG variation") * variation
    elif magnetic_variation_deg is not None:
        psi_deg += magnetic_variation_deg
    else:
        raise _InvalidFixError("HDG without variation (set magnetic_variation_deg)")
    return NmeaFix(t_s, kind, talker, utc, psi=wrap_angle(math.radians(psi_deg)))


def classify_line(line: bytes | str, t_s: float = 0.0, *, require_checksum: bool = True,
                  magnetic_variation_deg: float | None = None
                  ) -> tuple[str, NmeaFix | None, str]:
    """Classify and parse one line (without its newline); never raises on content.

    Parameters
    ----------
    line : bytes or str
        One received line; surrounding whitespace (``\\r``) is ignored.
    t_s : float, s
        Arrival time, copied into the fix.
    require_checksum : bool
        A sentence without ``*hh`` is ``truncated`` (default); ``False`` accepts it (for
        talkers that send no checksum).
    magnetic_variation_deg : float or None, deg, east positive
        Variation for HDG sentences that carry none (without it they are ``invalid``).

    Returns
    -------
    category : str
        One of :data:`LINE_CATEGORIES`.
    fix : NmeaFix or None
        The content when ``category == "accepted"``.
    reason : str
        Why a line was not accepted (empty when accepted).
    """
    if isinstance(line, (bytes, bytearray, memoryview)):
        try:
            text = bytes(line).decode("ascii")
        except UnicodeDecodeError:
            return "garbage", None, "non-ASCII bytes"
    else:
        text = str(line)
    text = text.strip()
    if not text:
        return "empty", None, "empty line"
    if not all(" " <= ch <= "~" for ch in text):
        return "garbage", None, "non-printable characters"
    if text[0] not in "$!":
        return "garbage", None, "does not start with $ or !"
    star = text.rfind("*")
    if star >= 0:
        body = text[1:star]
        given = text[star + 1:]
        if len(given) < 2 and all(c in "0123456789abcdefABCDEF" for c in given):
            return "truncated", None, "checksum cut short"
        if len(given) != 2 or not all(c in "0123456789abcdefABCDEF" for c in given):
            return "garbage", None, f"malformed checksum {given!r}"
        if int(given, 16) != nmea_checksum(body):
            return "checksum", None, "checksum mismatch"
    else:
        if require_checksum:
            return "truncated", None, "no checksum"
        body = text[1:]
    header = body.split(",", 1)[0]
    if not header.isalnum() or header.upper() != header:
        return "garbage", None, f"malformed header {header[:12]!r}"
    if header.startswith("P") or text[0] == "!":
        return "ignored", None, f"proprietary or encapsulated sentence {header[:12]}"
    if len(header) != 5:
        return "garbage", None, f"malformed header {header[:12]!r}"
    talker, kind = header[:2], header[2:]
    if kind not in _MIN_FIELDS:
        return "ignored", None, f"unsupported sentence {kind}"
    if body.count(",") < _MIN_FIELDS[kind]:
        return "truncated", None, f"{kind} with {body.count(',')} fields"
    try:
        msg = pynmea2.parse(text, check=False)
    except Exception as exc:  # a third-party parser on untrusted input: counted, not raised
        return "garbage", None, f"pynmea2: {type(exc).__name__}: {exc}"
    try:
        fix = _fix_from(msg, kind, talker, t_s, magnetic_variation_deg)
    except _InvalidFixError as exc:
        return "invalid", None, str(exc)
    return "accepted", fix, ""


class NmeaParser:
    """Counts and parses lines (:func:`classify_line`); thread-safe counters.

    Parameters
    ----------
    require_checksum : bool
        See :func:`classify_line`.
    magnetic_variation_deg : float or None, deg
        See :func:`classify_line`.
    """

    def __init__(self, *, require_checksum: bool = True,
                 magnetic_variation_deg: float | None = None) -> None:
        self.require_checksum = bool(require_checksum)
        self.magnetic_variation_deg = (None if magnetic_variation_deg is None
                                       else float(magnetic_variation_deg))
        self._lock = threading.Lock()
        self._counts = dict.fromkeys(READER_COUNTERS, 0)
        self.last_reason = ""
        """Why the newest rejected line was rejected (diagnostics)."""

    def feed(self, line: bytes | str, t_s: float) -> NmeaFix | None:
        """Classify one line, count it, return its fix if accepted."""
        try:
            category, fix, reason = classify_line(
                line, t_s, require_checksum=self.require_checksum,
                magnetic_variation_deg=self.magnetic_variation_deg)
        except Exception as exc:  # the reader must outlive any line: counted, kept
            category, fix, reason = "garbage", None, f"parser error {exc!r}"
        with self._lock:
            self._counts["lines"] += 1
            self._counts[category] += 1
            if fix is not None:
                self._counts[fix.sentence.lower()] += 1
            elif category not in ("empty", "ignored"):
                self.last_reason = reason
        return fix

    def count(self, key: str, amount: int = 1) -> None:
        """Add to a counter of :data:`READER_COUNTERS` (I/O events, drops)."""
        with self._lock:
            self._counts[key] += amount

    @property
    def counters(self) -> dict[str, int]:
        """A copy of the counts, keys :data:`READER_COUNTERS`."""
        with self._lock:
            return dict(self._counts)


# --------------------------------------------------------------------------- sources


class NmeaSource(NamedTuple):
    """A parsed ``[nmea] url``: ``kind`` is ``"udpin"``, ``"tcp"``, ``"serial"`` or
    ``"file"``; ``host``/``port`` for sockets, ``path`` (device, pyserial URL or file)
    and ``baud`` for serial ports and files."""

    kind: str
    host: str = ""
    port: int = 0
    path: str = ""
    baud: int = DEFAULT_BAUD


def _host_port(rest: str, url: str, key: str) -> tuple[str, int]:
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host or not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise ConfigError(f"{key}: expected HOST:PORT (port 0-65535) in {url!r}")
    return host.strip("[]"), int(port_text)


def parse_nmea_url(url: str, key: str = "nmea.url") -> NmeaSource:
    """Parse ``udpin:HOST:PORT`` (``udp:`` too), ``tcp:HOST:PORT``, ``serial:DEVICE``,
    ``serial:DEVICE:BAUD``, a bare device path (``/dev/ttyUSB0``, ``COM3``, with an
    optional ``:BAUD``) or ``file:PATH``; raise :class:`~usvgnc.errors.ConfigError` naming
    ``key`` otherwise."""
    if not isinstance(url, str) or not url.strip():
        raise ConfigError(f"{key}: must be a non-empty string, got {url!r}")
    url = url.strip()
    scheme, sep, rest = url.partition(":")
    scheme_l = scheme.lower()
    if sep and scheme_l in ("udpin", "udp"):
        host, port = _host_port(rest, url, key)
        return NmeaSource("udpin", host=host, port=port)
    if sep and scheme_l == "tcp":
        host, port = _host_port(rest, url, key)
        if port == 0:
            raise ConfigError(f"{key}: tcp port must be 1-65535 in {url!r}")
        return NmeaSource("tcp", host=host, port=port)
    if sep and scheme_l == "file":
        if not rest:
            raise ConfigError(f"{key}: file: needs a path in {url!r}")
        return NmeaSource("file", path=rest)
    if sep and scheme_l == "serial":
        device = rest
    elif url.startswith("/dev/") or re.fullmatch(r"COM\d+(:\d+)?", url, re.IGNORECASE):
        device = url
    else:
        raise ConfigError(f"{key}: unsupported NMEA source {url!r} (udpin:HOST:PORT, "
                          f"tcp:HOST:PORT, serial:DEVICE[:BAUD], a device path or "
                          f"file:PATH)")
    baud = DEFAULT_BAUD
    head, sep2, tail = device.rpartition(":")
    if sep2 and tail.isdigit() and head:
        device, baud = head, int(tail)
    if not device:
        raise ConfigError(f"{key}: serial source without a device in {url!r}")
    if baud <= 0:
        raise ConfigError(f"{key}: baud rate must be > 0 in {url!r}")
    return NmeaSource("serial", path=device, baud=baud)


class NmeaReader:
    """Reads NMEA lines on a background thread and queues the parsed fixes.

    Parameters
    ----------
    url : str
        The source (:func:`parse_nmea_url`).
    clock : callable
        Arrival clock (s); ``time.monotonic`` by default. File lines that start with a
        time in seconds and a blank (``"12.25 $GPGGA,..."``) are stamped ``t_open +
        (t_line - t_first)`` instead, ``t_open`` the clock when the file was opened:
        a recorded stream keeps its timing, however fast it is read.
    queue_size : int
        Fixes kept until :meth:`poll`; live sources drop the oldest beyond it (counted
        ``dropped``), a file waits.
    reconnect_s : float, s
        Wait before reopening a TCP connection or serial port that failed.
    require_checksum, magnetic_variation_deg
        Passed to :class:`NmeaParser`.
    key : str
        Configuration key named in errors.

    Opening errors of a UDP port, serial port or file raise
    :class:`~usvgnc.errors.ConfigError` in :meth:`start`; a TCP server that is not (yet)
    there is retried in the background. Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, url: str, *, clock: Callable[[], float] = time.monotonic,
                 queue_size: int = 10000, reconnect_s: float = 1.0,
                 require_checksum: bool = True, magnetic_variation_deg: float | None = None,
                 key: str = "nmea.url") -> None:
        self.source = parse_nmea_url(url, key)
        self.url = url
        self.key = key
        self.clock = clock
        if int(queue_size) < 1:
            raise ConfigError(f"{key}: queue_size must be >= 1, got {queue_size!r}")
        self.queue_size = int(queue_size)
        if not float(reconnect_s) > 0.0:
            raise ConfigError(f"{key}: reconnect_s must be > 0, got {reconnect_s!r}")
        self.reconnect_s = float(reconnect_s)
        self.parser = NmeaParser(require_checksum=require_checksum,
                                 magnetic_variation_deg=magnetic_variation_deg)
        self._fixes: collections.deque[NmeaFix] = collections.deque()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self._handle: Any = None  # socket, serial port or file
        self.address: tuple[str, int] | None = None
        """Bound UDP address (after :meth:`start`; the port is chosen when 0 was given)."""
        self.last_error = ""
        """The newest I/O error (diagnostics)."""

    # lifecycle ---------------------------------------------------------------

    def start(self) -> NmeaReader:
        """Open the source (errors raise here, see the class doc) and start reading."""
        if self._thread is not None:
            raise RuntimeError("NmeaReader.start: already started")
        src = self.source
        if src.kind != "tcp":
            self._handle = self._open()
        self._thread = threading.Thread(target=self._run, name=f"nmea-{src.kind}",
                                        daemon=True)
        self._thread.start()
        return self

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop the thread and close the source (idempotent)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)
        self._close_handle()
        with self._cond:
            self._cond.notify_all()

    def __enter__(self) -> NmeaReader:
        if self._thread is None:
            self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def done(self) -> bool:
        """The reader thread has ended (end of a file, or closed)."""
        return self._done.is_set()

    @property
    def counters(self) -> dict[str, int]:
        """Line and I/O counts, keys :data:`READER_COUNTERS`."""
        return self.parser.counters

    def poll(self, timeout_s: float = 0.0) -> list[NmeaFix]:
        """The fixes queued since the last call, oldest first; waits at most
        ``timeout_s`` (s) for one when none is queued."""
        with self._cond:
            if not self._fixes and timeout_s > 0.0 and not self._done.is_set():
                self._cond.wait(timeout_s)
            out = list(self._fixes)
            self._fixes.clear()
            self._cond.notify_all()
        return out

    # internals ---------------------------------------------------------------

    def _open(self) -> Any:
        src = self.source
        try:
            if src.kind == "udpin":
                sock = socket.socket(socket.AF_INET6 if ":" in src.host else socket.AF_INET,
                                     socket.SOCK_DGRAM)
                try:  # no SO_REUSEADDR: a port already taken must fail, not be shared
                    sock.bind((src.host, src.port))
                    sock.settimeout(0.1)
                except BaseException:
                    sock.close()
                    raise
                self.address = sock.getsockname()[:2]
                handle = sock
            elif src.kind == "tcp":
                handle = socket.create_connection((src.host, src.port), timeout=0.5)
                handle.settimeout(0.1)
            elif src.kind == "serial":
                import serial  # pyserial, only where a serial port is used

                handle = serial.serial_for_url(src.path, baudrate=src.baud, timeout=0.1)
            else:
                handle = open(src.path, "rb")  # closed by close()
        except (OSError, ValueError) as exc:
            if src.kind == "tcp":
                raise
            raise ConfigError(f"{self.key}: cannot open {self.url!r}: {exc}") from None
        self.parser.count("connects")
        return handle

    def _close_handle(self) -> None:
        handle, self._handle = self._handle, None
        if handle is not None:
            try:
                handle.close()
            except OSError as exc:
                self.last_error = str(exc)

    def _push(self, fix: NmeaFix, wait: bool) -> None:
        with self._cond:
            while wait and len(self._fixes) >= self.queue_size and not self._stop.is_set():
                self._cond.wait(0.1)
            if len(self._fixes) >= self.queue_size:
                self._fixes.popleft()
                self.parser.count("dropped")
            self._fixes.append(fix)
            self._cond.notify_all()

    def _line(self, raw: bytes, t_s: float, wait: bool = False) -> None:
        fix = self.parser.feed(raw, t_s)
        if fix is not None:
            self._push(fix, wait)

    def _io_error(self, exc: BaseException) -> None:
        self.parser.count("io_errors")
        self.last_error = f"{type(exc).__name__}: {exc}"

    def _run(self) -> None:
        try:
            kind = self.source.kind
            if kind == "udpin":
                self._run_udp()
            elif kind == "file":
                self._run_file()
            else:
                self._run_stream()
        finally:
            self._done.set()
            with self._cond:
                self._cond.notify_all()

    def _run_udp(self) -> None:
        sock = self._handle
        while not self._stop.is_set():
            try:
                data = sock.recv(65535)
            except TimeoutError:
                continue
            except OSError as exc:
                if self._stop.is_set():
                    return
                self._io_error(exc)
                time.sleep(0.05)
                continue
            t = self.clock()
            lines = data.split(b"\n")
            if lines and lines[-1] == b"" and len(lines) > 1:
                lines.pop()  # the newline ending the datagram
            for raw in lines:
                self._line(raw, t)

    def _run_file(self) -> None:
        fh = self._handle
        t_open = self.clock()
        t_first: float | None = None
        try:
            for raw in fh:
                if self._stop.is_set():
                    return
                raw = raw.rstrip(b"\n")
                t = None
                m = _PREFIX_RE.match(raw)
                if m is not None:
                    t_line = float(m.group(1))
                    if t_first is None:
                        t_first = t_line
                    t = t_open + (t_line - t_first)
                    raw = m.group(2)
                self._line(raw, self.clock() if t is None else t, wait=True)
        except OSError as exc:
            self._io_error(exc)

    def _read_chunk(self, handle: Any) -> bytes | None:
        """Bytes from a TCP socket or serial port; ``b""`` on a timeout, ``None`` on EOF."""
        if self.source.kind == "tcp":
            try:
                data = handle.recv(4096)
            except TimeoutError:
                return b""
            return data if data else None
        waiting = handle.in_waiting
        return handle.read(waiting if waiting else 1)

    def _run_stream(self) -> None:
        buf = b""
        while not self._stop.is_set():
            if self._handle is None:
                try:
                    self._handle = self._open()
                except (OSError, ConfigError) as exc:
                    self._io_error(exc)
                    self._stop.wait(self.reconnect_s)
                    continue
                buf = b""
            try:
                data = self._read_chunk(self._handle)
            except Exception as exc:  # socket or serial failure: count, reopen
                if self._stop.is_set():
                    return
                self._io_error(exc)
                self._close_handle()
                self._stop.wait(self.reconnect_s)
                continue
            if data is None:  # the server closed the connection
                self._io_error(ConnectionError("connection closed by the peer"))
                self._close_handle()
                self._stop.wait(self.reconnect_s)
                continue
            if not data:
                continue
            t = self.clock()
            buf += data
            *lines, buf = buf.split(b"\n")
            for raw in lines:
                self._line(raw, t)
            if len(buf) > _MAX_LINE_BYTES:
                self._line(buf, t)  # counted (garbage: no sentence is that long)
                buf = b""


# --------------------------------------------------------------------------- actuators


def _python(fn: Any) -> Any:
    """The plain-Python function of a kernel (cheaper than a compiled call from Python)."""
    return getattr(fn, "py_func", fn)


def _plant_spec(vp: Any):
    for spec in PLANTS.values():
        if isinstance(vp, spec.params_type):
            return spec
    raise ConfigError(f"nmea: no registered plant has parameters of type "
                      f"{type(vp).__name__}")


_CLIP_DT_S = 1e6
"""A step long enough for every actuator model to reach its (limited) command: the
plant's own actuator call then projects a pair onto its limits."""


def steady_actuators(vp: Any, u: float, r: float, *, guess: tuple[float, float] | None = None,
                     veh: Any = None, tol: float = 1e-12,
                     max_iter: int = 60) -> tuple[float, float]:
    """The actuator pair at which the plant's manoeuvring model holds surge ``u`` (m/s)
    and yaw rate ``r`` (rad/s): ``surge_acceleration(model, u, a, b) = 0`` and
    ``yaw_acceleration(model, r, a, b) = 0`` (eqs. 5 and 6 for Charlie), within the
    plant's actuator limits.

    Solved by a Levenberg-Marquardt iteration with finite-difference Jacobian, every
    iterate projected onto the limits by the plant's own actuator call; where the limits
    make the pair unreachable (a yaw rate beyond the rudder, a standing Charlie asked to
    turn) it returns the least-squares pair within them. ``u <= 0`` asks for the pair
    that holds ``u = 0`` (propellers stopped). Starts from ``guess`` (a previous
    solution), else from the plant's initial actuator state for ``u``; ``veh``, a state
    record of the plant, is reused for the projection when given.

    Returns
    -------
    (a, b) : tuple of float
        The pair in the order of :func:`~usvgnc.vehicles.plant.plant_inputs` (``n``,
        ``delta`` for Charlie; ``n_port``, ``n_stbd`` for the Otter).
    """
    spec = _plant_spec(vp)
    model = vp.model
    mtype = type(model)
    fu = _python(surge_acceleration.implementations[mtype])
    fr = _python(yaw_acceleration.implementations[mtype])
    u = max(float(u), 0.0)
    r = float(r)
    if veh is None:
        veh = spec.initial_state(vp, 0.0, 0.0, 0.0, u)
    actuate = plant_actuate
    inputs = plant_inputs

    def clip(a: float, b: float) -> tuple[float, float]:
        return inputs(vp, actuate(vp, veh, a, b, _CLIP_DT_S))

    def resid(a: float, b: float) -> tuple[float, float]:
        return fu(model, u, a, b), fr(model, r, a, b)

    if guess is None:
        guess = inputs(vp, spec.initial_state(vp, 0.0, 0.0, 0.0, u))
    a, b = clip(*guess)
    f0, f1 = resid(a, b)
    cost = f0 * f0 + f1 * f1
    lam = 1e-3
    for _ in range(max_iter):
        if max(abs(f0), abs(f1)) <= tol:
            break
        ha = 1e-6 * max(1.0, abs(a))
        hb = 1e-6 * max(1.0, abs(b))
        pa = resid(a + ha, b)
        ma = resid(a - ha, b)
        pb = resid(a, b + hb)
        mb = resid(a, b - hb)
        j00 = (pa[0] - ma[0]) / (2 * ha)
        j10 = (pa[1] - ma[1]) / (2 * ha)
        j01 = (pb[0] - mb[0]) / (2 * hb)
        j11 = (pb[1] - mb[1]) / (2 * hb)
        # normal equations (J^T J + lam diag) d = -J^T f
        g0 = j00 * f0 + j10 * f1
        g1 = j01 * f0 + j11 * f1
        a00 = j00 * j00 + j10 * j10
        a01 = j00 * j01 + j10 * j11
        a11 = j01 * j01 + j11 * j11
        improved = False
        while lam < 1e12:
            d00 = a00 + lam * (a00 + 1e-12)
            d11 = a11 + lam * (a11 + 1e-12)
            det = d00 * d11 - a01 * a01
            if det <= 0.0 or not math.isfinite(det):
                lam *= 10.0
                continue
            da = (-g0 * d11 + g1 * a01) / det
            db = (-g1 * d00 + g0 * a01) / det
            na, nb = clip(a + da, b + db)
            n0, n1 = resid(na, nb)
            ncost = n0 * n0 + n1 * n1
            if ncost < cost:
                a, b, f0, f1, cost = na, nb, n0, n1, ncost
                lam = max(lam * 0.1, 1e-9)
                improved = True
                break
            lam *= 10.0
        if not improved:
            break
    return float(a), float(b)


# --------------------------------------------------------------------------- navigator


class NmeaNavigator:
    """The EKF fed by NMEA fixes (module doc): ``solution(now_s) -> NavSolution | None``.

    Parameters
    ----------
    vp : plant parameters
        The vehicle (e.g. :data:`~usvgnc.vehicles.charlie.CHARLIE_DEFAULT`); its
        manoeuvring model is the filter's process model.
    reader : NmeaReader or None
        Polled at each :meth:`solution` call; fixes can also be given with :meth:`add`.
    origin : (lat_deg, lon_deg) or None
        Origin of the local NED plane; ``None``: the first position fix.
    sensors : SensorParams
        GPS and compass noise (``gps_sigma_m``, ``compass_sigma_rad``) and GPS latency
        for the filter (:func:`~usvgnc.navigation.ekf.ekf_params_from_vehicle`).
    ekf_params : EkfParams or None
        The filter's parameters while references are commanded, instead of those
        derived from ``vp`` and ``sensors`` (with a prior surge deviation
        :data:`NMEA_P0_U`: nothing says how fast the boat goes when the filter starts).
    hold_params : EkfParams or None
        Its parameters while nothing is commanded; default ``ekf_params`` with the
        random-walk yaw rate and the process noise :data:`HOLD_Q_U`, :data:`HOLD_Q_R`
        (module doc).
    max_gap_s : float, s
        After this long without any applied measurement the filter starts again from
        the next position and heading (no solution meanwhile).
    """

    def __init__(self, vp: Any, reader: NmeaReader | None = None, *,
                 origin: tuple[float, float] | None = None,
                 sensors: SensorParams = DEFAULT_SENSORS,
                 ekf_params: EkfParams | None = None, hold_params: EkfParams | None = None,
                 max_gap_s: float = 30.0) -> None:
        self.vp = vp
        self._spec = _plant_spec(vp)
        self.reader = reader
        self.params = check_ekf_params(ekf_params) if ekf_params is not None else (
            ekf_params_from_vehicle(vp, sensors, p0_u=NMEA_P0_U))
        self.hold_params = check_ekf_params(hold_params) if hold_params is not None else (
            self.params._replace(yaw_model=False, q_u=max(self.params.q_u, HOLD_Q_U),
                                 q_r=max(self.params.q_r, HOLD_Q_R)))
        if origin is not None:
            try:
                lat0, lon0 = (float(v) for v in origin)
                geodetic_to_ned(lat0, lon0, lat0, lon0)  # checks the ranges
            except (TypeError, ValueError) as exc:
                raise ConfigError(f"nmea: origin must be [lat_deg, lon_deg] within range, "
                                  f"got {origin!r} ({exc})") from None
            origin = (lat0, lon0)
        self._origin: tuple[float, float] | None = origin
        if not max_gap_s > 0.0:
            raise ConfigError(f"nmea: max_gap_s must be > 0, got {max_gap_s!r}")
        self.max_gap_s = float(max_gap_s)
        self._pending: list[tuple[float, int, NmeaFix]] = []
        self._seq = 0
        self._counts = dict.fromkeys(NAVIGATOR_COUNTERS, 0)
        self._refs: tuple[float, float] | None = None
        self._ref_target: tuple[float, float, float, float] | None = None  # u, r, a, b
        self._hold_target: tuple[float, float, float] | None = None  # u, a, b
        self._reset()

    def _reset(self) -> None:
        self.state = None  # EkfState once initialised
        self._veh = None  # the plant state record that carries the actuators
        self._t_filter = -math.inf
        self._first_pos: tuple[float, float, float] | None = None  # t, x, y
        self._first_psi: tuple[float, float] | None = None  # t, psi
        self._t_position = -math.inf
        self._t_heading = -math.inf
        self._t_hdt = -math.inf
        self._last_pos_utc: float | None = None
        self._sog: tuple[float, float] | None = None  # t, m/s

    # inputs ------------------------------------------------------------------

    def add(self, fixes: NmeaFix | Iterable[NmeaFix]) -> None:
        """Queue fixes (applied by :meth:`solution` in arrival order)."""
        if isinstance(fixes, NmeaFix):
            fixes = (fixes,)
        for fix in fixes:
            heapq.heappush(self._pending, (fix.t_s, self._seq, fix))
            self._seq += 1

    def set_references(self, u_ref: float | None, r_ref: float = 0.0) -> None:
        """The references being commanded, surge ``u_ref`` (m/s) and yaw rate ``r_ref``
        (rad/s), or ``None`` when nothing is commanded (module doc: what the filter then
        assumes). They drive the predictions made after this call."""
        if u_ref is None:
            self._refs = None
            return
        u_ref, r_ref = float(u_ref), float(r_ref)
        if not (math.isfinite(u_ref) and math.isfinite(r_ref)):
            raise ValueError(f"nmea: references must be finite, got {u_ref}, {r_ref}")
        self._refs = (u_ref, r_ref)

    # outputs -----------------------------------------------------------------

    @property
    def origin(self) -> tuple[float, float] | None:
        """``(lat_deg, lon_deg)`` of the local NED plane (``None`` before the first fix
        when no origin was given)."""
        return self._origin

    @property
    def ready(self) -> bool:
        """The filter has been initialised from a position and a heading."""
        return self.state is not None

    @property
    def counters(self) -> dict[str, int]:
        """Fix handling counts, keys :data:`NAVIGATOR_COUNTERS`."""
        return dict(self._counts)

    def fix_age_s(self, now_s: float) -> float:
        """Age (s) of the newest applied position fix at ``now_s``; ``inf`` before one."""
        return max(0.0, now_s - self._t_position)

    def heading_age_s(self, now_s: float) -> float:
        """Age (s) of the newest applied heading at ``now_s``; ``inf`` before one."""
        return max(0.0, now_s - self._t_heading)

    def solution(self, now_s: float) -> NavSolution | None:
        """Apply the fixes that arrived by ``now_s`` and predict to ``now_s`` (s, the
        reader's clock): the estimate as a :class:`~usvgnc.guidance.types.NavSolution`
        (NED about :attr:`origin`, SI, ``u`` through the water), or ``None`` before the
        first position and heading and after a silence longer than ``max_gap_s``."""
        now_s = float(now_s)
        if self.reader is not None:
            self.add(self.reader.poll(0.0))
        while self._pending and self._pending[0][0] <= now_s:
            self._apply(heapq.heappop(self._pending)[2])
        if self.state is None:
            return None
        if now_s - self._t_filter > self.max_gap_s:
            self._counts["resets"] += 1
            self._reset()
            return None
        st = self.state
        if now_s > self._t_filter:
            params, a, b, _ = self._process(st, now_s - self._t_filter)
            st = ekf_predict(params, st, a, b, now_s - self._t_filter)
        return ekf_solution(st)

    def navigation_message(self, now_s: float, t: float) -> dict[str, Any] | None:
        """The ``/navigation`` topic message (:mod:`usvgnc.runtime.topics`) at ``now_s``
        with time field ``t`` (s since the run's start), or ``None`` without a
        solution."""
        sol = self.solution(now_s)
        if sol is None:
            return None
        lat, lon = ned_to_geodetic(sol.x, sol.y, *self._origin)
        return {"t": float(t), "x": sol.x, "y": sol.y, "psi": sol.psi, "u": sol.u,
                "r": sol.r, "vx": sol.vx, "vy": sol.vy, "current_n": sol.current_n,
                "current_e": sol.current_e, "lat_deg": float(lat), "lon_deg": float(lon),
                "fix_age_s": self.fix_age_s(now_s), "source": "nmea"}

    # internals ---------------------------------------------------------------

    def _process(self, st, dt: float) -> tuple[EkfParams, float, float, Any]:
        """Filter parameters and actuator pair for a prediction over the next ``dt`` (s),
        and the plant state carrying the actuators (module doc)."""
        if self._refs is not None:
            u_t, r_t = self._refs
            cached = self._ref_target
            if cached is not None and cached[0] == u_t and cached[1] == r_t:
                a_t, b_t = cached[2], cached[3]
            else:
                a_t, b_t = steady_actuators(self.vp, u_t, r_t, veh=self._veh)
                self._ref_target = (u_t, r_t, a_t, b_t)
        else:
            u_t = max(float(st.xhat[IU]), 0.0)
            cached = self._hold_target
            if cached is not None and abs(cached[0] - u_t) <= _HOLD_RESOLVE_M_S:
                a_t, b_t = cached[1], cached[2]
            else:
                guess = None if cached is None else (cached[1], cached[2])
                a_t, b_t = steady_actuators(self.vp, u_t, 0.0, guess=guess, veh=self._veh)
                self._hold_target = (u_t, a_t, b_t)
        veh = plant_actuate(self.vp, self._veh, a_t, b_t, dt)
        a, b = plant_inputs(self.vp, veh)
        params = self.params if self._refs is not None else self.hold_params
        return params, float(a), float(b), veh

    def _advance(self, t: float) -> None:
        dt = t - self._t_filter
        if dt > 0.0:
            params, a, b, self._veh = self._process(self.state, dt)
            self.state = ekf_predict(params, self.state, a, b, dt)
            self._t_filter = t

    def _apply(self, fix: NmeaFix) -> None:
        t = fix.t_s
        if t < self._t_filter:
            self._counts["late"] += 1
            t = self._t_filter
        if self.state is not None and t - self._t_filter > self.max_gap_s:
            self._counts["resets"] += 1
            self._reset()
        if fix.sog is not None:
            self._counts["velocities"] += 1
            self._sog = (t, fix.sog)
        if fix.lat_deg is not None:
            self._apply_position(fix, t)
        if fix.psi is not None:
            self._apply_heading(fix, t)

    def _apply_position(self, fix: NmeaFix, t: float) -> None:
        if fix.utc_s is not None and fix.utc_s == self._last_pos_utc:
            self._counts["duplicate_position"] += 1
            return
        if self._origin is None:
            self._origin = (fix.lat_deg, fix.lon_deg)
        north, east = geodetic_to_ned(fix.lat_deg, fix.lon_deg, *self._origin)
        north, east = float(north), float(east)
        self._last_pos_utc = fix.utc_s
        if self.state is None:
            self._first_pos = (t, north, east)
            self._counts["positions"] += 1
            self._t_position = t
            self._try_init(t)
            return
        self._advance(t)
        self.state, ok = ekf_update_gps(self.params, self.state, north, east)
        if ok:
            self._counts["positions"] += 1
            self._t_position = t
        else:
            self._counts["positions_rejected"] += 1

    def _apply_heading(self, fix: NmeaFix, t: float) -> None:
        if fix.sentence == "HDT":
            self._t_hdt = t
        elif t - self._t_hdt < HDT_PREFERENCE_S:
            self._counts["hdg_skipped"] += 1
            return
        if self.state is None:
            self._first_psi = (t, fix.psi)
            self._counts["headings"] += 1
            self._t_heading = t
            self._try_init(t)
            return
        self._advance(t)
        self.state, ok = ekf_update_compass(self.params, self.state, fix.psi)
        if ok:
            self._counts["headings"] += 1
            self._t_heading = t
        else:
            self._counts["headings_rejected"] += 1

    def _try_init(self, t: float) -> None:
        """Start the filter once a position and a heading are in, at most ``max_gap_s``
        apart: the newest of each, through the filter's own first updates (variances
        ``sigma_gps^2``, ``sigma_compass^2``); surge from the newest speed over ground,
        else the surge reference, else 0."""
        if self._first_pos is None or self._first_psi is None:
            return
        if abs(self._first_pos[0] - self._first_psi[0]) > self.max_gap_s:
            return  # one of them is stale: wait for a fresh one
        _, north, east = self._first_pos
        psi = self._first_psi[1]
        if self._sog is not None and t - self._sog[0] <= 2.0:
            u0 = self._sog[1]
        elif self._refs is not None:
            u0 = max(self._refs[0], 0.0)
        else:
            u0 = 0.0
        st = initial_ekf_state(self.params, north, east, psi, u0)
        st, _ = ekf_update_gps(self.params, st, north, east)
        st, _ = ekf_update_compass(self.params, st, psi)
        self.state = st
        self._veh = self._spec.initial_state(self.vp, north, east, psi, u0)
        self._t_filter = t
