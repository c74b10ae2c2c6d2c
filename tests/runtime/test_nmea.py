"""NMEA 0183 input and the NMEA-fed EKF (usvgnc.runtime.nmea).

The truth is a kinematic boat (eq. 1, sway neglected): 1 m/s through the water in a
constant current, 50 s straight, a 180 deg turn at 3 deg/s (yaw rate first-order with a
1 s lag), then straight again; written as NMEA sentences by pynmea2 (its checksums) with
GPS noise of 1 m per axis (GGA + RMC of the same epoch at 1 Hz, VTG at 1 Hz) and compass
noise of 1 deg (HDT at 10 Hz, HDG at 1 Hz), then salted with faults of known categories.
"""

import math
import os
import socket
import time

import numpy as np
import pynmea2
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from nmea_sentences import gga, hdg, hdt, rmc, vtg

from usvgnc.errors import ConfigError
from usvgnc.geo.geodesy import geodetic_to_ned, ned_to_geodetic
from usvgnc.navigation.ekf import ekf_params_from_vehicle, ekf_predict, initial_ekf_state
from usvgnc.runtime.nmea import (
    LINE_CATEGORIES,
    NAVIGATOR_COUNTERS,
    READER_COUNTERS,
    NmeaFix,
    NmeaNavigator,
    NmeaParser,
    NmeaReader,
    NmeaSource,
    classify_line,
    nmea_checksum,
    parse_nmea_url,
    steady_actuators,
)
from usvgnc.runtime.topics import check_message
from usvgnc.vehicles.charlie import CHARLIE_DEFAULT
from usvgnc.vehicles.otter import OTTER_DEFAULT, propeller_rate

ORIGIN = (44.40, 8.93)
CURRENT = (0.2, -0.15)
U_WATER = 1.0
R_TURN = math.radians(3.0)
GPS_SIGMA_M = 1.0
COMPASS_SIGMA = math.radians(1.0)


# --------------------------------------------------------------------------- truth


class Truth:
    """The kinematic boat on a 0.01 s grid: ``t, x, y, psi, r, r_ref`` arrays."""

    def __init__(self, duration_s=150.0, dt=0.01, psi0_deg=30.0):
        n = round(duration_s / dt) + 1
        self.dt = dt
        self.t = np.arange(n) * dt
        self.r_ref = np.where((self.t >= 50.0) & (self.t < 110.0), R_TURN, 0.0)
        x = np.zeros(n)
        y = np.zeros(n)
        psi = np.zeros(n)
        r = np.zeros(n)
        psi[0] = math.radians(psi0_deg)
        for k in range(n - 1):
            r[k + 1] = r[k] + (self.r_ref[k] - r[k]) * dt / 1.0
            x[k + 1] = x[k] + dt * (U_WATER * math.cos(psi[k]) + CURRENT[0])
            y[k + 1] = y[k] + dt * (U_WATER * math.sin(psi[k]) + CURRENT[1])
            psi[k + 1] = psi[k] + dt * r[k]
        self.x, self.y, self.psi, self.r = x, y, psi, r
        self.vx = U_WATER * np.cos(psi) + CURRENT[0]
        self.vy = U_WATER * np.sin(psi) + CURRENT[1]

    def index(self, t_s):
        return round(t_s / self.dt)


def clean_stream(truth, seed=1, with_hdg=True):
    """``[(arrival t_s, line)]`` of the truth, in arrival order, and the per-type counts."""
    rng = np.random.default_rng(seed)
    out = []
    k_gps = np.arange(0, len(truth.t), round(1.0 / truth.dt))
    north = truth.x[k_gps] + rng.normal(0.0, GPS_SIGMA_M, len(k_gps))
    east = truth.y[k_gps] + rng.normal(0.0, GPS_SIGMA_M, len(k_gps))
    lat, lon = ned_to_geodetic(north, east, *ORIGIN)
    counts = {"gga": 0, "rmc": 0, "vtg": 0, "hdt": 0, "hdg": 0}
    for i, k in enumerate(k_gps):
        t = truth.t[k]
        sog = math.hypot(truth.vx[k], truth.vy[k])
        cog = math.atan2(truth.vy[k], truth.vx[k])
        out.append((t + 0.002, gga(t, lat[i], lon[i])))
        out.append((t + 0.004, rmc(t, lat[i], lon[i], sog, cog)))
        out.append((t + 0.006, vtg(cog, sog)))
        counts["gga"] += 1
        counts["rmc"] += 1
        counts["vtg"] += 1
        if with_hdg:
            out.append((t + 0.008, hdg(truth.psi[k] + rng.normal(0.0, COMPASS_SIGMA))))
            counts["hdg"] += 1
    for k in range(0, len(truth.t), round(0.1 / truth.dt)):
        out.append((truth.t[k] + 0.001,
                    hdt(truth.psi[k] + rng.normal(0.0, COMPASS_SIGMA))))
        counts["hdt"] += 1
    out.sort(key=lambda p: p[0])
    return out, counts


def _bad_checksum(line):
    body, cs = line.rsplit("*", 1)
    return f"{body}*{(int(cs, 16) ^ 0x5A):02X}"


def _with_checksum(body):
    return f"${body}*{nmea_checksum(body):02X}"


def fault_lines(seed=7):
    """``[(line bytes, category)]``: every fault kind of the brief, category by design."""
    rng = np.random.default_rng(seed)
    lat, lon = ned_to_geodetic(10.0, 20.0, *ORIGIN)
    good_gga = gga(3.0, float(lat), float(lon))
    good_hdt = hdt(0.5)
    faults = [
        (_bad_checksum(good_gga), "checksum"),
        (_bad_checksum(good_hdt), "checksum"),
        (_bad_checksum(vtg(0.3, 1.0)), "checksum"),
        ("hello, world", "garbage"),
        ("GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47", "garbage"),
        ("$GPGGA,123519*ZZ", "garbage"),
        (_with_checksum("gpgga,123519,4807.038,N"), "garbage"),
        (bytes(rng.integers(128, 256, 24, dtype=np.uint8)), "garbage"),
        (bytes(rng.integers(128, 256, 5, dtype=np.uint8)), "garbage"),
        (b"$GPGGA,\x00\x01\x02*00", "garbage"),
        (good_gga[:30], "truncated"),
        (good_hdt[:-3], "truncated"),
        (good_gga[:-1], "truncated"),
        (pynmea2.GGA("GP", "GGA", ("120000.00", "4424.000", "N")).render(), "truncated"),
        ("", "empty"),
        ("   ", "empty"),
        (pynmea2.GGA("GP", "GGA", ("120001.00", "", "", "", "", "0", "00", "", "", "M",
                                   "", "M", "", "")).render(), "invalid"),
        (gga(4.0, float(lat), float(lon), quality="0"), "invalid"),
        (rmc(4.0, float(lat), float(lon), 1.0, 0.0, status="V"), "invalid"),
        (pynmea2.HDT("HE", "HDT", ("", "T")).render(), "invalid"),
        (pynmea2.HDT("HE", "HDT", ("nan", "T")).render(), "invalid"),
        (pynmea2.GSV("GP", "GSV", ("3", "1", "11", "03", "03", "111", "00", "04", "15",
                                   "270", "00", "06", "01", "010", "00", "13", "06",
                                   "292", "00")).render(), "ignored"),
        ("$GPGSA,A,3,04,05,,09,12,,,24,,,,,2.5,1.3,2.1*39", "ignored"),
        ("$PGRME,15.0,M,45.0,M,25.0,M*1C", "ignored"),
        ("!AIVDM,1,1,,B,177KQJ5000G?tO`K>RA1wUbN0TKH,0*5C", "ignored"),
    ]
    return [(f.encode() if isinstance(f, str) else f, c) for f, c in faults]


def expected_counts(clean_counts, faults):
    exp = dict.fromkeys(READER_COUNTERS, 0)
    exp.update(clean_counts)
    exp["accepted"] = sum(clean_counts.values())
    for _, category in faults:
        exp[category] += 1
    exp["lines"] = exp["accepted"] + len(faults)
    return exp


def salted(stream, faults, seed=3):
    """The stream with the faults inserted at random places (each stamped like the line
    after it)."""
    rng = np.random.default_rng(seed)
    lines = [(t, line.encode()) for t, line in stream]
    slots = sorted(rng.choice(len(lines), len(faults), replace=False))
    for (fault, _), slot in zip(reversed(faults), reversed(slots), strict=True):
        lines.insert(int(slot), (lines[int(slot)][0], fault))
    return lines


@pytest.fixture(scope="module")
def truth():
    return Truth()


@pytest.fixture(scope="module")
def stream(truth):
    return clean_stream(truth)


def _wait(predicate, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


# --------------------------------------------------------------------------- parsing


@pytest.mark.parametrize(("line", "category"), fault_lines())
def test_every_fault_lands_in_its_category(line, category):
    got, fix, reason = classify_line(line, 1.0)
    assert (got, fix) == (category, None)
    assert reason


def test_checksum_is_pynmea2s():
    line = pynmea2.GGA("GN", "GGA", ("120000", "4424.000", "N", "00855.800", "E", "1", "08",
                                     "0.9", "1.0", "M", "47.0", "M", "", "")).render()
    body, cs = line[1:].split("*")
    assert nmea_checksum(body) == int(cs, 16)


def test_sentences_parse_to_si_and_radians():
    lat, lon = 44.4123456, -8.9312345
    t = 5.0
    fix = classify_line(gga(t, lat, lon, quality="4", talker="GN"), 2.5)[1]
    assert fix.sentence == "GGA" and fix.talker == "GN" and fix.quality == 4
    assert fix.t_s == 2.5
    assert fix.utc_s == pytest.approx(12 * 3600.0 + t)
    assert fix.lat_deg == pytest.approx(lat, abs=1e-8)
    assert fix.lon_deg == pytest.approx(lon, abs=1e-8)
    fix = classify_line(rmc(t, -lat, lon, 2.0, math.radians(270.0)), 0.0)[1]
    assert fix.lat_deg == pytest.approx(-lat, abs=1e-8)
    assert fix.sog == pytest.approx(2.0, abs=1e-3)
    assert fix.cog == pytest.approx(-math.pi / 2)
    fix = classify_line(vtg(math.radians(350.0), 1.5), 0.0)[1]
    assert fix.cog == pytest.approx(math.radians(-10.0)) and fix.sog == pytest.approx(1.5,
                                                                                      abs=1e-3)
    # heading 180 deg is +pi (the interval is (-pi, pi]), 359 deg is -1 deg
    assert classify_line(hdt(math.pi), 0.0)[1].psi == pytest.approx(math.pi)
    assert classify_line(hdt(math.radians(359.0)), 0.0)[1].psi == pytest.approx(
        math.radians(-1.0))
    fix = classify_line(hdg(math.radians(100.0)), 0.0)[1]
    assert fix.psi == pytest.approx(math.radians(100.0), abs=1e-4)


def test_hdg_without_variation_needs_one():
    line = pynmea2.HDG("HC", "HDG", ("90.0", "", "", "", "")).render()
    assert classify_line(line)[0] == "invalid"
    cat, fix, _ = classify_line(line, magnetic_variation_deg=-3.0)
    assert cat == "accepted"
    assert fix.psi == pytest.approx(math.radians(87.0))


def test_missing_checksum_is_truncated_unless_allowed():
    line = gga(1.0, 44.4, 8.9).rsplit("*", 1)[0]
    assert classify_line(line)[0] == "truncated"
    assert classify_line(line, require_checksum=False)[0] == "accepted"


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=120))
def test_any_bytes_are_counted_never_raised(raw):
    raw = raw.replace(b"\n", b"")
    category, fix, _ = classify_line(raw, 0.0)
    assert category in LINE_CATEGORIES
    assert (fix is not None) == (category == "accepted")
    parser = NmeaParser()
    parser.feed(raw, 0.0)
    parser.feed(b"$" + raw, 0.0)
    counts = parser.counters
    assert counts["lines"] == 2
    assert sum(counts[c] for c in LINE_CATEGORIES) == 2


_FIELD = st.text(alphabet="0123456789.-+,NSEWATVMKnaif ", max_size=12)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(["GPGGA", "GNRMC", "GPVTG", "HEHDT", "IIHDG"]),
       st.lists(_FIELD, min_size=0, max_size=16))
def test_sentences_with_a_good_checksum_and_any_fields_never_raise(header, fields):
    body = ",".join([header, *fields])
    line = f"${body}*{nmea_checksum(body):02X}"
    category, fix, _ = classify_line(line, 0.0)
    assert category in LINE_CATEGORIES
    if fix is not None:
        for value in (fix.lat_deg, fix.lon_deg, fix.psi, fix.cog, fix.sog):
            assert value is None or math.isfinite(value)
        if fix.psi is not None:
            assert -math.pi < fix.psi <= math.pi


# --------------------------------------------------------------------------- URLs


@pytest.mark.parametrize(("url", "source"), [
    ("udpin:0.0.0.0:10110", NmeaSource("udpin", host="0.0.0.0", port=10110)),
    ("udp:127.0.0.1:0", NmeaSource("udpin", host="127.0.0.1", port=0)),
    ("tcp:192.168.1.5:2000", NmeaSource("tcp", host="192.168.1.5", port=2000)),
    ("serial:/dev/ttyUSB0:4800", NmeaSource("serial", path="/dev/ttyUSB0", baud=4800)),
    ("serial:/dev/ttyUSB0", NmeaSource("serial", path="/dev/ttyUSB0", baud=4800)),
    ("/dev/ttyACM0:38400", NmeaSource("serial", path="/dev/ttyACM0", baud=38400)),
    ("/dev/ttyS1", NmeaSource("serial", path="/dev/ttyS1", baud=4800)),
    ("COM3", NmeaSource("serial", path="COM3", baud=4800)),
    ("file:data/run.nmea", NmeaSource("file", path="data/run.nmea")),
])
def test_urls(url, source):
    assert parse_nmea_url(url) == source


@pytest.mark.parametrize("url", ["", "udpin:10110", "udpin:host:99999", "tcp:host:0",
                                 "http://x", "mavlink:1", "file:"])
def test_bad_urls_name_the_key(url):
    with pytest.raises(ConfigError, match=r"^nmea\.url: "):
        parse_nmea_url(url)


def test_unopenable_sources_raise_config_errors(tmp_path):
    with pytest.raises(ConfigError, match=r"^nmea\.url: cannot open"):
        NmeaReader(f"file:{tmp_path / 'missing.nmea'}").start()
    with pytest.raises(ConfigError, match=r"^nmea\.url: cannot open"):
        NmeaReader(f"serial:{tmp_path / 'ttyNONE'}").start()


# --------------------------------------------------------------------------- readers


def _write_stream(path, lines):
    with open(path, "wb") as fh:
        for t, raw in lines:
            fh.write(f"{t:.3f} ".encode() + raw + b"\r\n")


def test_file_reader_counts_exactly_and_keeps_the_recorded_timing(tmp_path, stream):
    clean, counts = stream
    faults = fault_lines()
    lines = salted(clean, faults)
    path = tmp_path / "run.nmea"
    _write_stream(path, lines)
    with NmeaReader(f"file:{path}", clock=lambda: 1000.0, queue_size=64) as reader:
        fixes = []
        assert _wait(lambda: (fixes.extend(reader.poll(0.01)) or reader.done), 20.0)
        fixes.extend(reader.poll())
        got = reader.counters
    want = expected_counts(counts, faults)
    want["connects"] = 1
    assert got == want
    assert len(fixes) == want["accepted"]
    # stamps: t_open + (t_line - t_first); t_first is the first recorded stamp
    t_first = lines[0][0]
    expected_t = [1000.0 + round(t, 3) - round(t_first, 3) for t, raw in lines
                  if classify_line(raw)[0] == "accepted"]
    assert [f.t_s for f in fixes] == pytest.approx(expected_t, abs=1e-9)


def test_udp_reader_on_loopback(stream):
    clean, _ = stream
    faults = fault_lines()
    lines = [raw for _, raw in salted(clean[:120], faults)]
    want = dict.fromkeys(READER_COUNTERS, 0)
    for raw in lines:
        want[classify_line(raw)[0]] += 1
        fix = classify_line(raw)[1]
        if fix is not None:
            want[fix.sentence.lower()] += 1
    with NmeaReader("udpin:127.0.0.1:0") as reader, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        host, port = reader.address
        sent = 0
        fixes = []
        # a datagram per epoch, as NMEA-over-UDP gateways send (several lines each);
        # wait for the reader before the next so that no datagram is lost on loopback
        for i in range(0, len(lines), 4):
            chunk = lines[i:i + 4]
            tx.sendto(b"\r\n".join(chunk) + b"\r\n", (host, port))
            sent += len(chunk)
            assert _wait(lambda n=sent: reader.counters["lines"] >= n)
            fixes.extend(reader.poll())
        got = reader.counters
    want["lines"] = len(lines)
    want["connects"] = 1
    assert got == want
    assert len(fixes) == want["accepted"]
    assert all(f.t_s > 0.0 for f in fixes)
    assert [f.sentence for f in fixes] == [classify_line(raw)[1].sentence for raw in lines
                                           if classify_line(raw)[0] == "accepted"]


def test_tcp_reader_reconnects_after_the_server_hangs_up(stream):
    clean, _ = stream
    payload = b"".join(line.encode() + b"\r\n" for _, line in clean[:20])
    with socket.create_server(("127.0.0.1", 0)) as server:
        server.settimeout(5.0)
        port = server.getsockname()[1]
        with NmeaReader(f"tcp:127.0.0.1:{port}", reconnect_s=0.05) as reader:
            conn, _ = server.accept()
            with conn:
                # one line split across two writes arrives whole
                conn.sendall(payload[:37])
                time.sleep(0.05)
                conn.sendall(payload[37:])
                assert _wait(lambda: reader.counters["lines"] >= 20)
            conn2, _ = server.accept()  # the reader came back
            with conn2:
                conn2.sendall(b"$GPGSV,1,1,00*79\r\n")
                assert _wait(lambda: reader.counters["ignored"] >= 1)
            counts = reader.counters
            fixes = reader.poll()
    assert counts["accepted"] == 20 and counts["lines"] == 21
    assert counts["connects"] >= 2 and counts["io_errors"] >= 1
    assert len(fixes) == 20


def test_tcp_reader_waits_for_a_server_that_is_not_there():
    with socket.create_server(("127.0.0.1", 0)) as probe:
        port = probe.getsockname()[1]
    with NmeaReader(f"tcp:127.0.0.1:{port}", reconnect_s=0.02) as reader:
        assert _wait(lambda: reader.counters["io_errors"] >= 2)
        assert reader.counters["connects"] == 0
        assert not reader.done


def test_serial_reader_on_a_pseudo_terminal(stream):
    clean, _ = stream
    master, slave = os.openpty()
    try:
        with NmeaReader(f"serial:{os.ttyname(slave)}:9600") as reader:
            for _, line in clean[:30]:
                os.write(master, line.encode() + b"\r\n")
            os.write(master, b"\xde\xad\xbe\xef\r\n\r\n")
            assert _wait(lambda: reader.counters["lines"] >= 32)
            counts = reader.counters
            fixes = reader.poll()
    finally:
        os.close(slave)
        os.close(master)
    assert (counts["accepted"], counts["garbage"], counts["empty"]) == (30, 1, 1)
    assert len(fixes) == 30


def test_full_queue_drops_the_oldest_and_counts_it(stream):
    clean, _ = stream
    with NmeaReader("udpin:127.0.0.1:0", queue_size=5) as reader, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        tx.sendto(b"".join(line.encode() + b"\n" for _, line in clean[:12]), reader.address)
        assert _wait(lambda: reader.counters["lines"] >= 12)
        fixes = reader.poll()
        counts = reader.counters
    assert counts["dropped"] == 7
    assert [f.sentence for f in fixes] == [classify_line(line)[1].sentence
                                           for _, line in clean[7:12]]


def test_poll_waits_no_longer_than_its_timeout():
    with NmeaReader("udpin:127.0.0.1:0") as reader:
        t0 = time.monotonic()
        assert reader.poll(0.05) == []
        assert time.monotonic() - t0 < 0.5


# --------------------------------------------------------------------------- actuators


def _charlie_steady(u, r):
    """Eqs. 5-6 at rest, by fixed-point iteration (independent of the solver)."""
    m = CHARLIE_DEFAULT.model
    n2 = -(m.k_u * u + m.k_uu * u * u)
    delta = 0.0
    for _ in range(50):
        delta = -(m.k_r * r + m.k_rr * r * abs(r) + m.k_n * n2) / n2
        n2 = -(m.k_u * u + m.k_uu * u * u) / (1.0 + m.k_nndd * delta * delta)
    return math.sqrt(n2), delta


@pytest.mark.parametrize(("u", "r"), [(1.0, 0.0), (1.0, R_TURN), (0.7, -0.05),
                                      (0.3, 0.01)])
def test_steady_actuators_solve_eqs_5_and_6(u, r):
    n, delta = steady_actuators(CHARLIE_DEFAULT, u, r)
    n_ref, delta_ref = _charlie_steady(u, r)
    assert n == pytest.approx(n_ref, abs=1e-9)
    assert delta == pytest.approx(delta_ref, abs=1e-9)


@pytest.mark.parametrize(("u", "r"), [(1.5, 0.0), (2.0, math.radians(8.0)), (0.5, -0.1)])
def test_steady_actuators_of_the_otter(u, r):
    md = OTTER_DEFAULT.model
    tau_x = -(md.X_u + md.X_uu * abs(u)) * u
    tau_n = -(md.N_r + md.N_rr * abs(r)) * r
    rate = getattr(propeller_rate, "py_func", propeller_rate)
    port = rate(md, 0.5 * tau_x + 0.5 * tau_n / md.l_y)
    stbd = rate(md, 0.5 * tau_x - 0.5 * tau_n / md.l_y)
    a, b = steady_actuators(OTTER_DEFAULT, u, r)
    assert (a, b) == pytest.approx((port, stbd), rel=1e-8)


def test_steady_actuators_respect_the_limits():
    n, delta = steady_actuators(CHARLIE_DEFAULT, 3.0, 1.0)  # beyond the boat
    assert n == pytest.approx(CHARLIE_DEFAULT.n_max)
    assert abs(delta) <= CHARLIE_DEFAULT.delta_max + 1e-12
    n, delta = steady_actuators(CHARLIE_DEFAULT, -1.0, 0.0)  # stop
    assert n == pytest.approx(0.0, abs=1e-5)


def test_the_filter_holds_the_references_with_steady_actuators():
    p = ekf_params_from_vehicle(CHARLIE_DEFAULT)
    n, delta = steady_actuators(CHARLIE_DEFAULT, 0.8, R_TURN)
    st0 = initial_ekf_state(p, 0.0, 0.0, 0.0, 0.8, R_TURN)
    st1 = ekf_predict(p, st0, n, delta, 20.0)
    assert st1.xhat[3] == pytest.approx(0.8, abs=1e-9)
    assert st1.xhat[4] == pytest.approx(R_TURN, abs=1e-9)


# --------------------------------------------------------------------------- navigator


def _parsed(stream):
    return [classify_line(line, t)[1] for t, line in stream]


def _track(nav, truth, commanded, rate_hz=10.0, fixes=None):
    """Errors ``(t, position, heading, surge, current_n, current_e)`` at ``rate_hz``."""
    if fixes is not None:
        nav.add(fixes)
    rows = []
    step = round(1.0 / (rate_hz * truth.dt))
    for k in range(0, len(truth.t), step):
        if commanded:
            nav.set_references(U_WATER, float(truth.r_ref[k]))
        else:
            nav.set_references(None)
        sol = nav.solution(truth.t[k])
        if sol is None:
            continue
        rows.append((truth.t[k], math.hypot(sol.x - truth.x[k], sol.y - truth.y[k]),
                     math.remainder(sol.psi - truth.psi[k], 2 * math.pi), sol.u - U_WATER,
                     sol.current_n - CURRENT[0], sol.current_e - CURRENT[1]))
    return np.array(rows)


def test_tracks_the_boat_and_the_current_with_references(truth, stream):
    clean, counts = stream
    nav = NmeaNavigator(CHARLIE_DEFAULT, origin=ORIGIN)
    e = _track(nav, truth, commanded=True, fixes=_parsed(clean))
    after = e[e[:, 0] > 30.0]
    pos_rms = math.sqrt(np.mean(after[:, 1] ** 2))
    psi_rms = math.sqrt(np.mean(after[:, 2] ** 2))
    assert pos_rms < 0.5 * GPS_SIGMA_M and after[:, 1].max() < 1.5 * GPS_SIGMA_M
    assert psi_rms < 0.5 * COMPASS_SIGMA
    assert np.abs(after[:, 3]).max() < 0.05
    end = e[e[:, 0] > 120.0]
    assert np.abs(end[:, 4]).max() < 0.03 and np.abs(end[:, 5]).max() < 0.03
    nav.solution(truth.t[-1] + 1.0)  # the last epoch arrived after the last step
    c = nav.counters
    assert set(c) == set(NAVIGATOR_COUNTERS)
    # the RMC of each epoch repeats its GGA; the HDG gives way to the HDT
    assert c["duplicate_position"] == counts["rmc"]
    assert c["hdg_skipped"] == counts["hdg"]
    assert c["positions"] + c["positions_rejected"] == counts["gga"]
    assert c["headings"] + c["headings_rejected"] == counts["hdt"]
    assert c["velocities"] == counts["rmc"] + counts["vtg"]
    assert c["positions_rejected"] <= 2 and c["late"] == 0 and c["resets"] == 0


def test_tracks_the_boat_without_references(truth, stream):
    clean, _ = stream
    nav = NmeaNavigator(CHARLIE_DEFAULT, origin=ORIGIN)
    e = _track(nav, truth, commanded=False, fixes=_parsed(clean))
    after = e[e[:, 0] > 30.0]
    assert math.sqrt(np.mean(after[:, 1] ** 2)) < 0.8 * GPS_SIGMA_M
    assert math.sqrt(np.mean(after[:, 2] ** 2)) < 0.8 * COMPASS_SIGMA
    # surge and current separate once the boat has turned
    end = e[e[:, 0] > 130.0]
    assert np.abs(end[:, 4]).max() < 0.08 and np.abs(end[:, 5]).max() < 0.08
    assert np.abs(end[:, 3]).max() < 0.2


def test_hdg_alone_is_the_compass(truth):
    clean, _ = clean_stream(truth, seed=5)
    only_hdg = [(t, line) for t, line in clean if "HDT" not in line[:7]]
    nav = NmeaNavigator(CHARLIE_DEFAULT, origin=ORIGIN)
    e = _track(nav, truth, commanded=True, fixes=_parsed(only_hdg))
    after = e[e[:, 0] > 30.0]
    assert math.sqrt(np.mean(after[:, 2] ** 2)) < COMPASS_SIGMA
    assert nav.counters["hdg_skipped"] == 0


def test_no_solution_before_a_position_and_a_heading():
    lat, lon = 44.41, 8.95
    nav = NmeaNavigator(CHARLIE_DEFAULT)
    assert nav.solution(10.0) is None and nav.origin is None
    assert nav.fix_age_s(10.0) == math.inf
    nav.add(classify_line(gga(0.0, lat, lon), 10.0)[1])
    assert nav.solution(10.5) is None
    assert nav.origin == pytest.approx((lat, lon), abs=1e-9)  # the first fix
    nav.add(classify_line(hdt(math.radians(200.0)), 10.6)[1])
    sol = nav.solution(10.6)
    assert sol is not None and nav.ready
    assert (sol.x, sol.y) == pytest.approx((0.0, 0.0), abs=1e-6)
    assert sol.psi == pytest.approx(math.radians(-160.0))
    assert nav.fix_age_s(11.0) == pytest.approx(1.0)
    assert nav.heading_age_s(11.0) == pytest.approx(0.4)


@pytest.mark.parametrize("origin", [(91.0, 0.0), (float("nan"), 8.9), (44.0,)])
def test_bad_origin_is_a_config_error(origin):
    with pytest.raises(ConfigError, match=r"^nmea: origin"):
        NmeaNavigator(CHARLIE_DEFAULT, origin=origin)


def test_a_stale_first_position_does_not_start_the_filter():
    nav = NmeaNavigator(CHARLIE_DEFAULT, origin=ORIGIN, max_gap_s=5.0)
    nav.add([classify_line(gga(0.0, *ORIGIN), 0.0)[1], classify_line(hdt(0.0), 8.0)[1]])
    assert nav.solution(8.0) is None
    lat, lon = ned_to_geodetic(3.0, 4.0, *ORIGIN)
    nav.add(classify_line(gga(9.0, float(lat), float(lon)), 9.0)[1])
    sol = nav.solution(9.0)
    assert (sol.x, sol.y) == pytest.approx((3.0, 4.0), abs=1e-3)


def test_given_origin_maps_the_fix_to_ned():
    lat, lon = ned_to_geodetic(120.0, -45.0, *ORIGIN)
    nav = NmeaNavigator(CHARLIE_DEFAULT, origin=ORIGIN)
    nav.add([classify_line(gga(0.0, float(lat), float(lon)), 1.0)[1],
             classify_line(hdt(0.0), 1.0)[1]])
    sol = nav.solution(1.0)
    assert (sol.x, sol.y) == pytest.approx((120.0, -45.0), abs=1e-3)
    assert nav.origin == ORIGIN


def test_fixes_wait_for_their_time_and_late_ones_are_counted():
    nav = NmeaNavigator(CHARLIE_DEFAULT, origin=ORIGIN)
    nav.add([classify_line(gga(0.0, *ORIGIN), 1.0)[1], classify_line(hdt(0.0), 1.0)[1]])
    nav.solution(1.0)
    lat, lon = ned_to_geodetic(0.5, 0.0, *ORIGIN)
    future = classify_line(gga(1.0, float(lat), float(lon)), 3.0)[1]
    nav.add(future)
    nav.solution(2.0)
    assert nav.counters["positions"] == 1  # not yet
    nav.solution(3.0)
    assert nav.counters["positions"] == 2
    nav.add(NmeaFix(2.5, "HDT", "HE", psi=0.01))  # stamped before the filter's time
    nav.solution(3.1)
    assert nav.counters["late"] == 1 and nav.counters["headings"] == 2


def test_a_long_silence_restarts_the_filter():
    nav = NmeaNavigator(CHARLIE_DEFAULT, origin=ORIGIN, max_gap_s=5.0)
    nav.add([classify_line(gga(0.0, *ORIGIN), 0.0)[1], classify_line(hdt(0.0), 0.0)[1]])
    assert nav.solution(4.0) is not None
    assert nav.solution(6.0) is None
    assert nav.counters["resets"] == 1 and not nav.ready
    nav.add([classify_line(gga(9.0, *ORIGIN), 9.0)[1], classify_line(hdt(1.0), 9.0)[1]])
    assert nav.solution(9.0).psi == pytest.approx(1.0, abs=1e-2)


def test_end_to_end_file_replay_and_navigation_message(tmp_path, truth, stream):
    clean, _ = stream
    path = tmp_path / "run.nmea"
    _write_stream(path, salted(clean, fault_lines()))
    t_first = round(clean[0][0], 3)
    with NmeaReader(f"file:{path}", clock=lambda: 0.0) as reader:
        nav = NmeaNavigator(CHARLIE_DEFAULT, reader, origin=ORIGIN)
        assert _wait(lambda: reader.done, 20.0)
        errors, ages = [], []
        for k in range(0, len(truth.t), 10):
            nav.set_references(U_WATER, float(truth.r_ref[k]))
            now = truth.t[k] - t_first  # the reader's clock: 0 at the first line
            msg = nav.navigation_message(now, t=truth.t[k])
            if msg is None:
                continue
            check_message("/navigation", msg)
            if truth.t[k] > 30.0:
                north, east = geodetic_to_ned(msg["lat_deg"], msg["lon_deg"], *ORIGIN)
                assert (float(north), float(east)) == pytest.approx((msg["x"], msg["y"]),
                                                                    abs=1e-3)
                errors.append(math.hypot(msg["x"] - truth.x[k], msg["y"] - truth.y[k]))
                ages.append(msg["fix_age_s"])
                assert msg["source"] == "nmea"
    assert len(errors) > 1000
    # 1 Hz fixes: ages spread over [0, 1) s, longer only after a fix the gate rejected
    assert 0.4 < np.median(ages) < 0.6 and max(ages) < 2.05
    assert math.sqrt(np.mean(np.square(errors))) < 0.5 * GPS_SIGMA_M


def test_reader_thread_survives_a_failing_parser(monkeypatch):
    """An exception out of the parser is counted as garbage; the thread reads on."""
    import usvgnc.runtime.nmea as nmea

    calls = {"n": 0}
    real = nmea.classify_line

    def flaky(line, t_s=0.0, **kw):
        calls["n"] += 1
        if calls["n"] == 1:
            raise RuntimeError("boom")
        return real(line, t_s, **kw)

    monkeypatch.setattr(nmea, "classify_line", flaky)
    with NmeaReader("udpin:127.0.0.1:0") as reader, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        tx.sendto(hdt(0.1).encode() + b"\n" + hdt(0.2).encode() + b"\n", reader.address)
        assert _wait(lambda: reader.counters["lines"] >= 2)
        counts = reader.counters
        assert reader.parser.last_reason.startswith("parser error")
        tx.sendto(hdt(0.3).encode(), reader.address)
        assert _wait(lambda: reader.counters["lines"] >= 3)
        assert not reader.done
        counts = reader.counters
    assert (counts["garbage"], counts["accepted"]) == (1, 2)
