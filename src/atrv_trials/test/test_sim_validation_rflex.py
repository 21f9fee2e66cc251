"""Acceptance subset through the wire: the straight pull of test_world_validation, with the base
commanded as the bridge would, by rFLEX MOT_AXIS_SET_DIR packets (atrv_base_bridge's codec) over
pyserial to the SimRig's rFLEX pty, the world stepped by its RealTimeLoop at 4x real time. The
arm side (magnet, clutches open) goes through the arm plant. Human door, two start poses without
a robot-door collision; the simulated maximum opening must match the kinematic prediction within
the paper's simulation deviation (4.2 deg). Full grid: bench/bench_sim_validation.py --drive rflex.
"""

import math

import pytest

from atrv_trials.sim_validation import PAPER_SIM_DEVIATION_DEG, straight_pull_rflex

PAPER_MAX_DEVIATION_RAD = math.radians(PAPER_SIM_DEVIATION_DEG['human'][0])


@pytest.mark.parametrize('theta3_deg,gamma_deg', [(0, 0), (30, 30)])
def test_straight_pull_through_rflex_matches_the_kinematics(human_case, tmp_path, theta3_deg,
                                                            gamma_deg):
    robot, obj, model = human_case
    theta3, gamma = math.radians(theta3_deg), math.radians(gamma_deg)
    predicted = model.predict_straight(theta3, gamma)
    result = straight_pull_rflex(robot, obj, theta3, gamma, speed_mps=0.05, rate=4.0,
                                 device_dir=str(tmp_path), wall_timeout_s=30.0)
    # the base really moved by what went over the wire, and the link stayed healthy
    stats = result.rflex_stats
    assert stats['axis_commands'] > 20 and stats['reports_tx'] > 0, stats
    assert stats['checksum_errors'] == 0 and stats['framing_errors'] == 0, stats
    assert stats['failsafe_stops'] == 0, stats      # resent often enough at 4x real time
    assert result.travel_m > 0.2, result.travel_m   # travel read back from the reports
    assert not result.door_collision, result.collisions
    assert result.end_reason == 'breakaway', result.end_reason
    deviation = result.max_opening_attached - predicted.max_opening
    assert abs(deviation) <= PAPER_MAX_DEVIATION_RAD, math.degrees(deviation)
    # momentum: released by the breakaway, the door swings on
    assert result.max_opening > result.max_opening_attached + math.radians(1.0)
