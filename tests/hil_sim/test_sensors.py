"""Sensors: exact rates, configured noise, dropouts, latency, deterministic and independent seeds."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hil_sim.sensors import (
    Dvl,
    DvlParams,
    DvlReading,
    Gnss,
    GnssFix,
    GnssParams,
    Gyro,
    GyroParams,
    GyroReading,
    Heading,
    HeadingParams,
    HeadingReading,
    SensorSuite,
    Timing,
    Truth,
)
from planner.errors import ConfigError

STEP_NS = 10_000_000  # a 100 Hz plant
TRUTH = Truth(x_m=3.0, y_m=-2.0, psi_rad=0.5, u_mps=0.15, v_mps=-0.02, r_rad_s=0.1)


def _run(sensor: object, seconds: float, truth: Truth = TRUTH, step_ns: int = STEP_NS) -> list:
    out: list = []
    for k in range(round(seconds * 1e9 / step_ns) + 1):
        out.extend(sensor.poll(k * step_ns, truth))  # type: ignore[attr-defined]
    return out


def test_readings_are_frozen_dataclasses_with_t_ns_first() -> None:
    for cls in (GnssFix, HeadingReading, GyroReading, DvlReading):
        assert dataclasses.fields(cls)[0].name == "t_ns"
    fix = GnssFix(1, 2.0, 3.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fix.x_m = 0.0  # type: ignore[misc]


@pytest.mark.parametrize("rate_hz,expected", [(5.0, 51), (50.0, 501), (1.0, 11)])
def test_sample_times_are_exactly_on_the_rate_grid(rate_hz: float, expected: int) -> None:
    r = _run(Gnss(GnssParams(Timing(rate_hz)), seed=1), 10.0)
    period = round(1e9 / rate_hz)
    assert [x.t_ns for x in r] == [k * period for k in range(expected)]


def test_rate_that_does_not_divide_the_plant_step_keeps_its_own_grid() -> None:
    r = _run(Gyro(GyroParams(Timing(3.0, offset_s=0.05)), seed=1), 10.0)
    period = round(1e9 / 3.0)
    assert [x.t_ns for x in r] == [50_000_000 + k * period for k in range(30)]


def test_gnss_noise_sd_and_mean_match_the_configuration() -> None:
    r = _run(Gnss(GnssParams(Timing(100.0), noise_sd_m=0.05), seed=2), 200.0)
    x = np.array([f.x_m for f in r]) - TRUTH.x_m
    y = np.array([f.y_m for f in r]) - TRUTH.y_m
    assert len(r) == 20001
    for e in (x, y):
        assert np.std(e) == pytest.approx(0.05, rel=0.03)       # sd of the estimate: 0.5 %
        assert abs(np.mean(e)) < 4 * 0.05 / math.sqrt(e.size)
    assert abs(np.corrcoef(x, y)[0, 1]) < 0.03


def test_heading_noise_bias_and_deviation_match_the_configuration() -> None:
    p = HeadingParams(Timing(100.0), kind="compass", noise_sd_deg=2.0, bias_deg=3.0, deviation_deg=1.5)
    r = _run(Heading(p, seed=3), 100.0)
    e = np.degrees(np.array([h.heading_rad for h in r]) - TRUTH.psi_rad)
    assert np.std(e) == pytest.approx(2.0, rel=0.04)
    assert np.mean(e) == pytest.approx(3.0 + 1.5 * math.sin(TRUTH.psi_rad), abs=0.1)


def test_heading_is_wrapped_to_minus_pi_pi() -> None:
    r = _run(Heading(HeadingParams(Timing(50.0), kind="dual_antenna", noise_sd_deg=5.0), seed=4), 10.0,
             truth=Truth(0.0, 0.0, math.pi - 0.01))
    h = np.array([x.heading_rad for x in r])
    assert np.all(h >= -math.pi) and np.all(h < math.pi) and np.any(h < 0) and np.any(h > 3.0)


def test_dual_antenna_heading_rejects_a_magnetic_deviation() -> None:
    with pytest.raises(ConfigError, match="deviation"):
        HeadingParams(Timing(10.0), kind="dual_antenna", deviation_deg=1.0)


def test_gyro_white_noise_and_constant_bias_match_the_configuration() -> None:
    r = _run(Gyro(GyroParams(Timing(100.0), noise_sd_deg_s=0.5, bias_deg_s=0.2), seed=5), 100.0)
    e = np.degrees(np.array([g.yaw_rate_rad_s for g in r]) - TRUTH.r_rad_s)
    assert np.std(e) == pytest.approx(0.5, rel=0.04)
    assert np.mean(e) == pytest.approx(0.2, abs=0.02)


def test_gyro_bias_random_walk_grows_with_the_configured_density() -> None:
    q, seconds = 0.1, 10.0   # deg/s/sqrt(s): var of the bias after T = q^2 T
    finals = []
    for seed in range(300):
        g = Gyro(GyroParams(Timing(10.0), noise_sd_deg_s=0.0, bias_walk_deg_s_sqrt_s=q), seed=seed)
        _run(g, seconds, step_ns=100_000_000)
        finals.append(math.degrees(g.bias_rad_s))
    # 101 samples -> 101 increments of q sqrt(0.1)
    assert np.var(finals) == pytest.approx(q**2 * 0.1 * 101, rel=0.2)


def test_gnss_bias_random_walk_is_zero_when_off_and_wanders_when_on() -> None:
    off = Gnss(GnssParams(Timing(10.0), noise_sd_m=0.0), seed=1)
    on = Gnss(GnssParams(Timing(10.0), noise_sd_m=0.0, bias_walk_m_sqrt_s=0.05), seed=1)
    assert all(f.x_m == TRUTH.x_m for f in _run(off, 5.0))
    assert np.std([f.x_m for f in _run(on, 50.0)]) > 0.01


def test_dvl_noise_matches_the_configuration() -> None:
    r = _run(Dvl(DvlParams(Timing(100.0), noise_sd_mps=0.01), seed=6), 100.0)
    assert np.std([d.u_mps - TRUTH.u_mps for d in r]) == pytest.approx(0.01, rel=0.04)
    assert np.std([d.v_mps - TRUTH.v_mps for d in r]) == pytest.approx(0.01, rel=0.04)


def test_dropout_fraction_matches_the_probability() -> None:
    s = Gnss(GnssParams(Timing(100.0, dropout_prob=0.2)), seed=7)
    r = _run(s, 100.0)
    assert s.taken == 10001 and s.dropped + len(r) == s.taken
    assert s.dropped / s.taken == pytest.approx(0.2, abs=0.015)   # binomial sd 0.004


def test_scheduled_outages_deliver_nothing_inside_the_windows() -> None:
    s = Gyro(GyroParams(Timing(50.0, outages_s=((2.0, 3.0), (5.5, 5.6)))), seed=8)
    t = np.array([g.t_ns for g in _run(s, 10.0)]) * 1e-9
    assert not np.any((t >= 2.0) & (t < 3.0)) and not np.any((t >= 5.5) & (t < 5.6))
    assert len(t) == 501 - 50 - 5 and s.dropped == 55


def test_dropouts_do_not_change_the_noise_of_the_samples_that_remain() -> None:
    full = _run(Gnss(GnssParams(Timing(20.0)), seed=9), 20.0)
    lossy = _run(Gnss(GnssParams(Timing(20.0, dropout_prob=0.3, outages_s=((4.0, 6.0),))), seed=9), 20.0)
    by_t = {f.t_ns: f for f in full}
    assert 0 < len(lossy) < len(full) and all(by_t[f.t_ns] == f for f in lossy)


def test_latency_delays_delivery_not_the_time_stamp() -> None:
    s = Gnss(GnssParams(Timing(5.0, latency_s=0.15)), seed=10)
    delivered: list[tuple[int, int]] = []
    for k in range(201):
        delivered += [(k * STEP_NS, f.t_ns) for f in s.poll(k * STEP_NS, TRUTH)]
    assert [ts for _, ts in delivered] == [k * 200_000_000 for k in range(10)]
    assert all(t_poll == ts + 150_000_000 for t_poll, ts in delivered)


def test_reading_uses_the_truth_of_the_poll_that_takes_the_sample() -> None:
    s = Gnss(GnssParams(Timing(10.0), noise_sd_m=0.0), seed=1)
    assert s.poll(0, Truth(1.0, 2.0, 0.0)) == [GnssFix(0, 1.0, 2.0)]
    assert s.poll(50_000_000, Truth(9.0, 9.0, 0.0)) == []
    assert s.poll(100_000_000, Truth(4.0, 5.0, 0.0)) == [GnssFix(100_000_000, 4.0, 5.0)]


def _suite(seed: int, dvl: bool) -> SensorSuite:
    return SensorSuite(seed, gnss=GnssParams(Timing(5.0)), heading=HeadingParams(Timing(10.0)),
                       gyro=GyroParams(Timing(50.0)), dvl=DvlParams(Timing(5.0)) if dvl else None)


def test_same_seed_same_readings_other_seed_other_readings() -> None:
    a, b, c = _run(_suite(1, True), 5.0), _run(_suite(1, True), 5.0), _run(_suite(2, True), 5.0)
    assert a == b and a != c
    assert {type(x) for x in a} == {GnssFix, HeadingReading, GyroReading, DvlReading}


def test_adding_a_sensor_does_not_change_the_others() -> None:
    with_dvl = [x for x in _run(_suite(3, True), 5.0) if not isinstance(x, DvlReading)]
    assert with_dvl == _run(_suite(3, False), 5.0)


@pytest.mark.parametrize("kwargs", [{"rate_hz": 0.0}, {"rate_hz": 10.0, "dropout_prob": 1.5},
                                    {"rate_hz": 10.0, "outages_s": ((3.0, 1.0),)},
                                    {"rate_hz": 10.0, "latency_s": -1.0}])
def test_invalid_timing_is_a_config_error(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        Timing(**kwargs)
