"""Breakaway detection on its own, with plain numbers: the grasp sensor, the pins, the progress
model and the joint agreement, and the order the detector trusts them in."""

import math

import pytest

from door_opening_behavior.breakaway import (
    PINS_RELOCKED,
    BreakawayDetector,
    JointAgreement,
    ProgressModel,
    grasp_lost,
)

DT = 0.02


def progress() -> ProgressModel:
    return ProgressModel(response_time_s=0.15, tolerance_m=0.15, tolerance_fraction=0.25)


def test_grasp_lost_only_when_the_sensor_reports_no_contact():
    assert 'grasp lost (breakaway)' in grasp_lost(False, '0.300 m into the drive')
    assert '0.300 m into the drive' in grasp_lost(False, '0.300 m into the drive')
    assert grasp_lost(True, 'x') is None
    assert grasp_lost(None, 'x') is None          # no sensor: nothing to say


def test_progress_that_follows_a_lagging_base_is_no_mismatch():
    model, base = progress(), progress()          # a base that is exactly the model
    travel = 0.0
    for _ in range(200):                          # 4 s at 1 m/s
        base.update(1.0, 0.0, DT)
        travel = base.expected_m
        assert model.update(1.0, travel, DT) is None
    assert travel > 3.5


def test_a_base_that_does_not_move_is_a_mismatch_within_a_few_tenths_of_a_second():
    model = progress()
    ticks = 1
    while (why := model.update(1.0, 0.0, DT)) is None and ticks < 100:
        ticks += 1
    assert why is not None and 'progress mismatch' in why and 'odometry 0.000 m' in why
    # expected travel passes 0.15 m + 25 % of itself at 0.2 m, about 0.33 s in
    assert 0.25 < ticks * DT < 0.45


def test_restart_takes_up_the_model_from_odometry():
    model = progress()
    model.restart(travel_m=2.0, speed_mps=1.0)    # 2 m nobody counted, base at speed
    travel = 2.0
    for _ in range(50):
        travel += 1.0 * DT
        assert model.update(1.0, travel, DT) is None
    assert model.expected_m == pytest.approx(travel)


def test_joints_must_disagree_several_ticks_in_a_row():
    joints = JointAgreement(tolerance_rad=math.radians(10.0), samples=3)
    expected = {'wrist_yaw_joint': 0.3}
    off = {'wrist_yaw_joint': 0.3 + math.radians(15.0)}
    assert joints.update(off, expected) is None
    assert joints.update(off, expected) is None
    assert joints.update({'wrist_yaw_joint': 0.31}, expected) is None   # agrees: count resets
    assert joints.update(off, expected) is None
    assert joints.update(off, expected) is None
    why = joints.update(off, expected)
    assert why is not None and 'wrist_yaw_joint at 32.2 deg' in why and 'expects 17.2' in why


def test_unknown_joints_are_not_a_disagreement():
    joints = JointAgreement(tolerance_rad=math.radians(10.0), samples=1)
    expected = {'base_yaw_joint': 0.0, 'wrist_yaw_joint': 0.3}
    assert joints.update({'base_yaw_joint': math.nan}, expected) is None
    assert joints.update({}, expected) is None
    assert joints.mismatches == 0


def _check(detector, **kwargs):
    args = dict(grasp_attached=True, clutch_engaged=False, travel_m=0.0, commanded_mps=1.0,
                dt_s=DT, measured_joints_rad={'wrist_yaw_joint': 1.5},
                expected_joints_rad={'wrist_yaw_joint': 0.3})
    args.update(kwargs)
    return detector.check(**args)


def test_the_detector_trusts_the_sensor_first_then_the_pins_then_progress_then_joints():
    def detector():
        return BreakawayDetector(progress(), JointAgreement(math.radians(10.0), samples=1))
    assert 'grasp sensor' in _check(detector(), grasp_attached=False, clutch_engaged=True)
    assert _check(detector(), clutch_engaged=True) == PINS_RELOCKED
    assert 'progress mismatch' in _check(detector(), travel_m=5.0)
    assert 'breakaway: wrist_yaw_joint' in _check(detector())
    assert _check(detector(), expected_joints_rad=None) is None   # no solution: no comparison


def test_without_current_odometry_only_the_sensors_count():
    d = BreakawayDetector(progress(), JointAgreement(math.radians(10.0), samples=1))
    assert _check(d, travel_m=5.0, odometry_current=False) is None
    assert d.progress.expected_m == 0.0           # the model did not advance either
    assert _check(d, clutch_engaged=True, odometry_current=False) == PINS_RELOCKED
