"""Odometry from per-axis reports: integration, REP-103 sign, jumps, wrap, covariance."""

import math

import pytest

from atrv_base_bridge.codec import MotorReport
from atrv_base_bridge.conversions import RflexScale, to_i32
from atrv_base_bridge.odometry import OdometryConfig, OdometryIntegrator

SCALE = RflexScale(143214.0, 37781.0)


def feed(odo, distance_m, bearing_rad, v=0.0, w=0.0):
    odo.update(MotorReport(0, 0, 0, to_i32(SCALE.distance_raw(distance_m)),
                           SCALE.distance_raw(v), 0, 0))
    return odo.update(MotorReport(0, 0, 1, to_i32(SCALE.angle_raw(bearing_rad)),
                                  SCALE.angle_raw(w), 0, 0))


def test_straight_line():
    odo = OdometryIntegrator(SCALE)
    feed(odo, 10.0, 0.0)  # first reports only set the reference
    for i in range(1, 11):
        assert feed(odo, 10.0 + 0.03 * i, 0.0, v=0.3)
    est = odo.estimate()
    assert est.x_m == pytest.approx(0.3, abs=1e-4) and est.y_m == pytest.approx(0.0)
    assert est.v_mps == pytest.approx(0.3, abs=1e-4)
    # ten 3 cm steps: variance grows with the distance, the heading's too (no turn)
    cfg = OdometryConfig()
    assert est.pose_covariance[0] == pytest.approx(10 * (cfg.distance_sigma_per_m * 0.03) ** 2,
                                                  rel=1e-3)
    assert est.pose_covariance[7] == est.pose_covariance[0]
    assert est.pose_covariance[35] == pytest.approx(10 * (cfg.heading_sigma_per_m * 0.03) ** 2,
                                                   rel=1e-3)


def test_positive_bearing_turns_left_rep103():
    odo = OdometryIntegrator(SCALE)
    feed(odo, 0.0, 0.0)
    for i in range(1, 41):  # quarter circle of radius 1 m, counter-clockwise
        feed(odo, i * (math.pi / 2) / 40, i * (math.pi / 2) / 40)
    est = odo.estimate()
    assert est.yaw_rad == pytest.approx(math.pi / 2, abs=1e-3)
    assert est.x_m == pytest.approx(1.0, abs=2e-3) and est.y_m == pytest.approx(1.0, abs=2e-3)


def test_absurd_jump_rejected_and_counted():
    odo = OdometryIntegrator(SCALE, OdometryConfig(max_jump_m=0.5, max_jump_rad=0.5))
    feed(odo, 0.0, 0.0)
    feed(odo, 0.1, 0.0)
    feed(odo, 100.1, 3.0)  # controller reset / corrupted report
    feed(odo, 100.2, 3.0)
    est = odo.estimate()
    assert est.x_m == pytest.approx(0.2, abs=1e-4) and est.yaw_rad == pytest.approx(0.0)
    assert odo.stats.jumps_rejected == 2


def test_counter_wraparound_is_a_small_step():
    odo = OdometryIntegrator(SCALE)
    top = 2**31 - 10
    odo.update(MotorReport(0, 0, 0, top, 0, 0, 0))
    odo.update(MotorReport(0, 0, 1, 0, 0, 0, 0))
    odo.update(MotorReport(0, 0, 0, to_i32(top + 1000), 0, 0, 0))
    odo.update(MotorReport(0, 0, 1, 0, 0, 0, 0))
    assert odo.estimate().x_m == pytest.approx(1000 / 143214.0)


def test_lost_rotation_report_still_counts_distance():
    odo = OdometryIntegrator(SCALE)
    feed(odo, 0.0, 0.0)
    odo.update(MotorReport(0, 0, 0, SCALE.distance_raw(0.1), 0, 0, 0))
    odo.update(MotorReport(0, 0, 0, SCALE.distance_raw(0.2), 0, 0, 0))
    odo.update(MotorReport(0, 0, 1, 0, 0, 0, 0))
    assert odo.estimate().x_m == pytest.approx(0.2, abs=1e-4)


def test_unknown_axis_ignored():
    odo = OdometryIntegrator(SCALE)
    assert not odo.update(MotorReport(0, 0, 5, 123, 0, 0, 0))
    assert odo.stats.unknown_axis == 1
