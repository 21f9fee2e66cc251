"""The paper's procedure runner (atrv_trials.paper_procedure) on one start pose per object, on
the MuJoCo world without ROS: the achieved opening against the kinematic model, the marks, a
pose the base cannot take, and the table's summary line. The whole 4 x 16 table is
`door_trials sweep --procedure paper` (docs/sweep-paper.md)."""

import math

import pytest

from atrv_common.profiles import load_objects, load_robot_geometry
from atrv_trials.paper_procedure import (
    DRAWER_BOUND_M,
    PAPER_SPEED_MPS,
    PaperCase,
    object_table,
    paper_markdown,
    run_case,
    summarize,
)
from atrv_trials.sim_validation import PAPER_SIM_DEVIATION_DEG
from door_opening_behavior.kinematics import load_robot, model_for

ROBOT = load_robot_geometry()
OBJECTS = load_objects()
ARM = load_robot().arm


@pytest.mark.parametrize('name,theta3_deg,gamma_deg', [
    ('cabinet', 30, 0), ('human', 0, 0), ('cage', 0, 0), ('drawer', 60, 30)])
def test_one_pose_per_object_matches_the_model(name, theta3_deg, gamma_deg):
    obj = OBJECTS[name]
    model = model_for(obj, ARM)
    case = run_case(ROBOT, obj, model, math.radians(theta3_deg), math.radians(gamma_deg),
                    speed_mps=PAPER_SPEED_MPS)
    assert not case.not_run and not case.collided, case
    assert case.end in ('breakaway', 'stall', 'travel')
    assert not case.premature
    if case.kind == 'door':
        assert abs(math.degrees(case.error)) <= PAPER_SIM_DEVIATION_DEG[name][0], case
    else:
        assert abs(case.error) <= DRAWER_BOUND_M, case
    assert case.after_release >= case.achieved
    row = object_table([case]).splitlines()[-1]
    assert row.startswith(f'| {theta3_deg} | {gamma_deg} | ')


def test_a_pose_the_base_cannot_take_is_listed_with_its_reason():
    obj = OBJECTS['human']
    case = run_case(ROBOT, obj, model_for(obj, ARM), math.radians(90), math.radians(90))
    assert case.not_run.startswith('the robot (') and 'wall' in case.not_run
    assert case.achieved is None and case.error is None
    assert '| not run |' in object_table([case])


def _case(achieved_deg, *, contacts=(), end='breakaway', travel=1.0, not_run=''):
    return PaperCase('human', 'door', 0.0, 0.0, math.radians(50.0), 'arm_stretched', 1.0,
                     None if not_run else math.radians(achieved_deg),
                     None if not_run else math.radians(achieved_deg), travel, end,
                     tuple(contacts), 100.0, not_run)


def test_statistics_leave_out_contacts_and_mark_premature_releases():
    cases = [_case(51.0), _case(48.0), _case(30.0, contacts=('door-base',)),
             _case(44.0, travel=0.9), _case(0.0, not_run='overlaps the wall')]
    summary = summarize(cases)
    assert summary.count == 3 and summary.collided == 1 and summary.not_run == 1
    assert summary.premature == 1
    assert summary.max_abs == pytest.approx(6.0)
    errors = [1.0, -2.0, -6.0]
    mean = sum(errors) / 3
    assert summary.std == pytest.approx(math.sqrt(sum((e - mean) ** 2 for e in errors) / 3))
    table = paper_markdown({'human': cases}, command='door_trials sweep --procedure paper',
                           speed_mps=0.02)
    assert '- human: max |error| 6.00 deg' in table
    assert "(the paper's Table 2: 4.2 / 0.9 deg)" in table
    marks = [line.split(' | ')[10] for line in table.splitlines() if line.startswith('| 0 |')]
    assert marks == ['', '', '*', 'P', '']
