"""Simulated GPS, compass and gyro: rates, outages, noise, outliers, latency, geodesy."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usvgnc.errors import ConfigError
from usvgnc.navigation.sensors import (
    DEFAULT_SENSORS,
    SensorParams,
    draw_sensor_noise,
    gps_fix_geodetic,
    gps_fix_ned,
    inject_gps_outlier,
    latency_steps,
    measure,
    sample_mask,
)
from usvgnc.navigation.step import initial_nav_state, make_nav_params, navigation_step
from usvgnc.vehicles.charlie import VehicleState

DT = 0.1
# WGS84 (NIMA TR8350.2), for an independent metres-per-degree reference
_A = 6378137.0
_E2 = 6.69437999014e-3
LAT0, LON0 = 44.4, 8.9  # Genoa


def test_defaults_are_the_documented_charlie_like_sensors():
    assert DEFAULT_SENSORS == SensorParams()
    assert DEFAULT_SENSORS.gps_rate_hz == 1.0
    assert DEFAULT_SENSORS.gps_sigma_m == 1.0
    assert DEFAULT_SENSORS.compass_rate_hz == 10.0
    assert DEFAULT_SENSORS.compass_sigma_rad == pytest.approx(math.pi / 180.0)
    assert DEFAULT_SENSORS.gyro_sigma_rad_s == pytest.approx(0.2 * math.pi / 180.0)


def test_rates_first_fix_at_step_zero_and_mean_rate_exact():
    noise = draw_sensor_noise(DEFAULT_SENSORS, 1000, DT, np.random.default_rng(0))
    fixes = np.flatnonzero(noise.gps_valid)
    assert fixes[0] == 0
    assert np.all(np.diff(fixes) == 10)  # 1 Hz at dt = 0.1
    assert noise.compass_valid.all() and noise.gyro_valid.all()  # 10 Hz = every step
    # a rate that does not divide 1/dt keeps its mean rate exactly
    mask = sample_mask(3.0, 1000, DT)  # 100 s at 3 Hz
    assert mask[0] and mask.sum() == 300
    assert not sample_mask(0.0, 100, DT).any()


def test_outages_remove_fixes_inside_the_window_only():
    noise = draw_sensor_noise(DEFAULT_SENSORS, 3000, DT, np.random.default_rng(1),
                              gps_outages=[(100.0, 130.0), (200.0, 200.5)])
    t = DT * np.arange(3000)
    fix_t = t[noise.gps_valid]
    assert not np.any((fix_t >= 100.0 - 1e-9) & (fix_t < 130.0 - 1e-9))
    assert np.isclose(fix_t, 99.0).any() and np.isclose(fix_t, 130.0).any()
    assert not np.isclose(fix_t, 200.0).any() and np.isclose(fix_t, 201.0).any()
    assert noise.compass_valid.all()  # outages are GPS outages
    # an outage at t = 0 delays the first fix
    late = draw_sensor_noise(DEFAULT_SENSORS, 100, DT, np.random.default_rng(1),
                             gps_outages=[(0.0, 2.5)])
    assert np.flatnonzero(late.gps_valid)[0] == 30


def test_noise_statistics_match_the_parameters():
    p = SensorParams(gps_sigma_m=2.0, compass_sigma_rad=0.05, gyro_sigma_rad_s=0.01,
                     gps_outlier_prob=0.02, gps_outlier_m=50.0)
    n = 200_000
    noise = draw_sensor_noise(p, n, DT, np.random.default_rng(2))
    # sample std within 4 standard errors (se of a std ~ sigma / sqrt(2 n))
    for arr, sigma in ((noise.gps_noise[:, 0], 2.0), (noise.gps_noise[:, 1], 2.0),
                       (noise.compass_noise, 0.05), (noise.gyro_noise, 0.01)):
        assert abs(arr.std() - sigma) < 4.0 * sigma / math.sqrt(2 * n)
        assert abs(arr.mean()) < 4.0 * sigma / math.sqrt(n)
    length = np.hypot(noise.gps_outlier[:, 0], noise.gps_outlier[:, 1])
    is_out = length > 0.0
    np.testing.assert_allclose(length[is_out], 50.0)
    # binomial count within 4 standard deviations
    assert abs(is_out.sum() - 0.02 * n) < 4.0 * math.sqrt(n * 0.02 * 0.98)


def test_draws_use_common_random_numbers_across_parameters():
    a = draw_sensor_noise(DEFAULT_SENSORS, 500, DT, np.random.default_rng(3))
    b = draw_sensor_noise(DEFAULT_SENSORS._replace(gps_sigma_m=3.0, gps_rate_hz=5.0), 500,
                          DT, np.random.default_rng(3))
    np.testing.assert_allclose(b.gps_noise, 3.0 * a.gps_noise, rtol=1e-15)
    np.testing.assert_array_equal(b.compass_noise, a.compass_noise)
    again = draw_sensor_noise(DEFAULT_SENSORS, 500, DT, np.random.default_rng(3))
    for x, y in zip(a, again, strict=True):
        np.testing.assert_array_equal(x, y)


def test_measure_applies_noise_bias_and_wraps_the_heading():
    p = SensorParams(compass_bias_rad=0.02, gyro_bias_rad_s=0.001)
    noise = draw_sensor_noise(p, 20, DT, np.random.default_rng(4))
    m = measure(p, noise, 0, math.pi - 0.01, 0.05, 10.0, -5.0)
    assert m.gps_ok and m.compass_ok and m.gyro_ok
    assert m.gps_x == 10.0 + noise.gps_noise[0, 0]
    assert m.gps_y == -5.0 + noise.gps_noise[0, 1]
    expected = math.pi - 0.01 + 0.02 + noise.compass_noise[0]
    expected = (expected + math.pi) % (2 * math.pi) - math.pi
    assert -math.pi < m.psi <= math.pi
    assert m.psi == pytest.approx(expected, abs=1e-12)
    assert m.r == pytest.approx(0.05 + 0.001 + noise.gyro_noise[0], abs=1e-15)
    m3 = measure(p, noise, 3, 0.0, 0.0, 0.0, 0.0)
    assert not m3.gps_ok and m3.compass_ok
    beyond = measure(p, noise, 20, 0.0, 0.0, 0.0, 0.0)  # past the noise record
    assert not (beyond.gps_ok or beyond.compass_ok or beyond.gyro_ok)


def test_inject_gps_outlier_returns_a_new_record():
    noise = draw_sensor_noise(DEFAULT_SENSORS, 100, DT, np.random.default_rng(5))
    bad = inject_gps_outlier(noise, 50, 30.0, -40.0)
    assert tuple(bad.gps_outlier[50]) == (30.0, -40.0)
    assert not noise.gps_outlier.any()  # the input is untouched
    with pytest.raises(ValueError, match="no GPS fix at step 51"):
        inject_gps_outlier(noise, 51, 1.0, 1.0)
    with pytest.raises(ValueError, match="outside the run"):
        inject_gps_outlier(noise, 100, 1.0, 1.0)


@pytest.mark.parametrize("latency_s", [0.0, 0.3, 1.0])
def test_gps_reads_the_position_latency_steps_ago(latency_s):
    sensors = SensorParams(gps_latency_s=latency_s, gps_rate_hz=10.0)
    params = make_nav_params(DT, sensors=sensors)
    L = latency_steps(latency_s, DT)
    assert params.gps_latency_steps == L
    assert params.ekf.gps_latency_s == pytest.approx(L * DT)
    st = initial_nav_state(params, 0.0, 0.0, 0.0, 1.0)
    noise = draw_sensor_noise(params.sensors, 40, DT, np.random.default_rng(6))
    for k in range(40):
        truth = VehicleState(float(k), 2.0 * k, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        st, _ = navigation_step(params, st, truth, 0.0, 0.0, 1.0, 0.0, k, noise, DT)
        lagged = st.pos_buffer[(k + 1) % (L + 1)]
        assert tuple(lagged) == ((k - L, 2.0 * (k - L)) if k >= L else (0.0, 0.0))


@settings(max_examples=40, deadline=None)
@given(st.floats(-3000.0, 3000.0), st.floats(-3000.0, 3000.0))
def test_geodetic_fix_round_trip(north, east):
    lat, lon = gps_fix_geodetic(north, east, (LAT0, LON0))
    n2, e2 = gps_fix_ned(lat, lon, (LAT0, LON0))
    assert abs(n2 - north) < 1e-6 and abs(e2 - east) < 1e-6


def test_geodetic_fix_matches_the_meridian_radius():
    # 100 m north = 100 / M(lat) rad with M = a (1 - e^2) / (1 - e^2 sin^2 lat)^1.5
    s2 = math.sin(math.radians(LAT0)) ** 2
    m_per_deg = _A * (1.0 - _E2) / (1.0 - _E2 * s2) ** 1.5 * math.pi / 180.0
    lat, lon = gps_fix_geodetic(100.0, 0.0, (LAT0, LON0, 5.0))
    assert float(lat) - LAT0 == pytest.approx(100.0 / m_per_deg, rel=1e-6)
    assert float(lon) == pytest.approx(LON0, abs=1e-12)
    with pytest.raises(ValueError, match="origin must be"):
        gps_fix_geodetic(0.0, 0.0, (LAT0,))


@pytest.mark.parametrize(("field", "value", "message"), [
    ("gps_sigma_m", -1.0, "navigation: gps_sigma_m must be >= 0, got -1"),
    ("gps_rate_hz", float("nan"), "navigation: gps_rate_hz must be finite, got nan"),
    ("gps_outlier_prob", 1.5, "navigation: gps_outlier_prob must be within [0, 1], got 1.5"),
    ("compass_rate_hz", "fast", "navigation: compass_rate_hz must be a number, got 'fast'"),
])
def test_bad_sensor_parameters_are_named(field, value, message):
    p = DEFAULT_SENSORS._replace(**{field: value})
    with pytest.raises(ConfigError) as exc:
        draw_sensor_noise(p, 10, DT, np.random.default_rng(0))
    assert str(exc.value) == message


def test_bad_outages_and_arguments_are_named():
    rng = np.random.default_rng(0)
    with pytest.raises(ConfigError, match=r"gps_outage\[0\] needs 0 <= start < end"):
        draw_sensor_noise(DEFAULT_SENSORS, 10, DT, rng, gps_outages=[(5.0, 2.0)])
    with pytest.raises(ConfigError, match=r"gps_outage\[1\] must be \(start, end\)"):
        draw_sensor_noise(DEFAULT_SENSORS, 10, DT, rng, gps_outages=[(1.0, 2.0), (3.0,)])
    with pytest.raises(ConfigError, match="dt must be > 0"):
        draw_sensor_noise(DEFAULT_SENSORS, 10, 0.0, rng)
    with pytest.raises(ConfigError, match=r"rng must be a numpy\.random\.Generator"):
        draw_sensor_noise(DEFAULT_SENSORS, 10, DT, 42)
    with pytest.raises(TypeError):
        SensorParams(gps_rate=1.0)  # unknown field
