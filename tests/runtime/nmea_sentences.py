"""NMEA 0183 sentences for the tests, rendered by pynmea2 (correct checksums)."""

import math

import pynmea2

VARIATION_DEG = 2.0  # east
DEVIATION_DEG = -0.5  # west
KNOT = 1852.0 / 3600.0


def _dm(value, width):
    a = abs(value)
    d = int(a)
    return f"{d:0{width}d}{(a - d) * 60.0:09.6f}"


def _utc(t_s):
    s = 12 * 3600.0 + t_s
    return f"{int(s // 3600):02d}{int(s % 3600 // 60):02d}{s % 60:05.2f}"


def _deg360(a_rad):
    return math.degrees(a_rad) % 360.0


def gga(t_s, lat, lon, quality="1", talker="GP"):
    return pynmea2.GGA(talker, "GGA", (
        _utc(t_s), _dm(lat, 2), "N" if lat >= 0 else "S", _dm(lon, 3),
        "E" if lon >= 0 else "W", quality, "08", "0.9", "10.0", "M", "47.0", "M", "",
        "")).render()


def rmc(t_s, lat, lon, sog_m_s, cog_rad, status="A", talker="GN"):
    return pynmea2.RMC(talker, "RMC", (
        _utc(t_s), status, _dm(lat, 2), "N" if lat >= 0 else "S", _dm(lon, 3),
        "E" if lon >= 0 else "W", f"{sog_m_s / KNOT:.3f}", f"{_deg360(cog_rad):.2f}",
        "010124", "2.0", "E", "A")).render()


def vtg(cog_rad, sog_m_s, talker="GP"):
    return pynmea2.VTG(talker, "VTG", (
        f"{_deg360(cog_rad):.2f}", "T", "", "M", f"{sog_m_s / KNOT:.3f}", "N",
        f"{sog_m_s * 3.6:.3f}", "K", "A")).render()


def hdt(psi_rad, talker="HE"):
    return pynmea2.HDT(talker, "HDT", (f"{_deg360(psi_rad):.2f}", "T")).render()


def hdg(psi_true_rad, talker="II"):
    magnetic = math.degrees(psi_true_rad) - VARIATION_DEG - DEVIATION_DEG
    return pynmea2.HDG(talker, "HDG", (
        f"{magnetic % 360.0:.2f}", f"{abs(DEVIATION_DEG):.1f}", "W",
        f"{VARIATION_DEG:.1f}", "E")).render()
