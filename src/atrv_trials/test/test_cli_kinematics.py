"""door_trials predict / map / plan / correct, through cli.main and the installed executable."""

import csv
import json
import math
import subprocess

import pytest

from atrv_common.profiles import load_objects
from atrv_trials import cli
from atrv_trials.processes import find_install_dir
from door_opening_behavior import kinematics as K

EXE = find_install_dir() / 'atrv_trials' / 'lib' / 'atrv_trials' / 'door_trials'


def run(capsys, *argv):
    code = cli.main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_predict_grid_json_schema_human(capsys):
    code, out, _ = run(capsys, 'predict', '--door', 'human', '--grid', '30', '--json')
    assert code == 0
    doc = json.loads(out)
    assert doc['door'] == 'human' and doc['radius_m'] == 0.88 and doc['knob_m'] == 0.03
    cases = doc['cases']
    assert len(cases) == 16
    assert {(c['theta3_deg'], c['gamma_deg']) for c in cases} == \
        {(t, g) for t in (0, 30, 60, 90) for g in (0, 30, 60, 90)}
    model = K.model_for(load_objects()['human'], K.load_robot().arm)
    for c in cases:
        assert {'theta3_deg', 'gamma_deg', 'max_opening_deg', 'success', 'limit'} <= set(c)
        assert c['limit'] in K.LIMITS
        pred = model.predict_straight(math.radians(c['theta3_deg']),
                                      math.radians(c['gamma_deg']))
        assert c['max_opening_deg'] == pytest.approx(math.degrees(pred.max_opening), abs=1e-3)
        assert c['success'] is pred.success


def test_installed_executable_prints_the_same_json():
    result = subprocess.run([str(EXE), 'predict', '--door', 'human', '--grid', '30', '--json'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert len(json.loads(result.stdout)['cases']) == 16


def test_predict_single_and_drawer_units(capsys):
    code, out, _ = run(capsys, 'predict', '--door', 'drawer', '--theta3', '0', '--gamma', '0',
                       '--json')
    assert code == 0
    case = json.loads(out)['cases'][0]
    assert case['max_opening_m'] == pytest.approx(0.578) and case['limit'] == 'drawer_end'
    assert 'max_opening_deg' not in case
    code, out, _ = run(capsys, 'predict', '--door', 'human', '--theta3', '0', '--gamma', '0')
    assert code == 0 and '38.22 deg' in out and 'arm_stretched' in out


def test_custom_door_from_the_command_line(capsys):
    code, out, _ = run(capsys, 'predict', '--radius', '1.2', '--knob', '0.05', '--theta3', '30',
                       '--gamma', '45', '--json')
    assert code == 0
    doc = json.loads(out)
    assert (doc['door'], doc['radius_m'], doc['knob_m']) == ('custom', 1.2, 0.05)
    first_door = next(o for o in load_objects().values() if o.kind == 'door')
    success = K.door_success_angle(1.2, first_door.success_clearance_m)
    expected = K.DoorModel(1.2, 0.05, K.load_robot().arm, success).predict_straight(
        math.radians(30), math.radians(45))
    assert doc['success_threshold_deg'] == pytest.approx(math.degrees(success), abs=1e-3)
    assert doc['cases'][0]['max_opening_deg'] == pytest.approx(
        math.degrees(expected.max_opening), abs=1e-3)
    # A named profile with its knob overridden keeps the profile's radius.
    code, out, _ = run(capsys, 'predict', '--door', 'cage', '--knob', '0.1', '--grid', '90',
                       '--json')
    assert json.loads(out)['knob_m'] == 0.1 and json.loads(out)['radius_m'] == 1.79


@pytest.mark.parametrize('argv,message', [
    (['predict', '--door', 'nope', '--grid', '30'], 'unknown object'),
    (['predict', '--grid', '30'], '--door'),
    (['predict', '--radius', '-1', '--grid', '30'], '--radius'),
    (['predict', '--door', 'human', '--theta3', 'nan', '--gamma', '0'], '--theta3'),
    (['predict', '--door', 'human', '--theta3', '10'], '--grid'),
    (['predict', '--door', 'human', '--grid', '0'], 'step'),
    (['predict', '--radius', '1', '--travel', '1', '--grid', '30'], 'not both'),
    (['plan', '--door', 'human', '--free-space', '0,0;1,1'], 'polygon'),
])
def test_bad_arguments_give_a_clear_error(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert message in err and 'Traceback' not in err


def test_map_writes_png_and_csv(capsys, tmp_path):
    out = tmp_path / 'human.png'
    code, text, _ = run(capsys, 'map', '--door', 'human', '--out', str(out), '--step', '5',
                        '--curves')
    assert code == 0
    for path in (out, tmp_path / 'human_vs_theta3.png', tmp_path / 'human_vs_gamma.png'):
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    rows = list(csv.DictReader(open(tmp_path / 'human.csv')))
    assert len(rows) == 19 * 19
    succeeded = sum(int(r['success']) for r in rows)
    assert f'{succeeded} of 361' in text
    row = next(r for r in rows if r['theta3_deg'] == '0.0' and r['gamma_deg'] == '0.0')
    assert float(row['max_opening_deg']) == pytest.approx(38.2246, abs=1e-3)


def test_plan_json_and_corridor(capsys):
    code, out, _ = run(capsys, 'plan', '--door', 'human', '--objective', 'time', '--step', '2',
                       '--json')
    assert code == 0
    doc = json.loads(out)
    assert doc['found'] and doc['success'] and doc['objective'] == 'time'
    assert doc['drive_m'] == pytest.approx(doc['success_travel_m'])
    code, out, _ = run(capsys, 'plan', '--door', 'human', '--corridor', '0.5', '--json',
                       '--step', '5')
    assert code == 1 and json.loads(out)['found'] is False


def test_plan_as_door_opener_matches_the_behaviours_own_choice(capsys):
    """`plan --as-door-opener` prints the pose door_opener's plan_trial picks with 'auto'."""
    from door_opening_behavior.approach import Pose2D
    from door_opening_behavior.door_estimator import plan_trial

    code, out, _ = run(capsys, 'plan', '--door', 'human', '--as-door-opener', '--speed', '1.0',
                       '--accel', '1.0', '--json')
    assert code == 0
    doc = json.loads(out)
    plan = plan_trial(load_objects()['human'], K.load_robot(), Pose2D(2.0, 0.0, 0.0),
                      None, None, speed_mps=1.0, accel_mps2=1.0)
    assert doc['theta3_deg'] == pytest.approx(math.degrees(plan.theta3_0_rad), abs=1e-6)
    assert doc['gamma_deg'] == pytest.approx(math.degrees(plan.gamma_rad), abs=1e-6)
    assert doc['success'] and doc['how'].startswith('fastest to success')
    code, _, err = run(capsys, 'plan', '--door', 'human', '--as-door-opener', '--speed', 'nan')
    assert code == 2 and '--speed' in err


def test_correct_counts_the_sixteen_poses(capsys, tmp_path):
    code, out, _ = run(capsys, 'correct', '--door', 'human', '--json', '--plot-dir',
                       str(tmp_path))
    pngs = sorted(tmp_path.glob('human_t3_*_g_*.png'))
    assert len(pngs) == 16 and pngs[0].read_bytes()[:4] == b'\x89PNG'
    assert code == 0
    doc = json.loads(out)
    assert len(doc['cases']) == 16
    assert doc['straight_successes'] == sum(c['straight']['success'] for c in doc['cases'])
    assert doc['corrected_successes'] == sum(c['corrected']['success'] for c in doc['cases'])
    # docs/kinematics.md: the human door, straight 7 of 16, course-corrected 14 of 16
    assert (doc['straight_successes'], doc['corrected_successes']) == (7, 14)


# ---- a left-hinged door: its own angles in and out, the right door's results mirrored --------

def _json(capsys, *argv):
    code, out, err = run(capsys, *argv, '--json')
    assert code == 0, err
    return json.loads(out)


def test_predict_on_the_left_door_is_the_right_door_at_negated_angles(capsys):
    left = _json(capsys, 'predict', '--door', 'human_left', '--theta3', '-30', '--gamma', '-60')
    right = _json(capsys, 'predict', '--door', 'human', '--theta3', '30', '--gamma', '60')
    assert (left['hinge_side'], right['hinge_side']) == ('left', 'right')
    (lc,), (rc,) = left['cases'], right['cases']
    assert (lc['theta3_deg'], lc['gamma_deg']) == (-30, -60)
    assert {k: v for k, v in lc.items() if not k.endswith('_deg') or k.startswith('max')} == \
        {k: v for k, v in rc.items() if not k.endswith('_deg') or k.startswith('max')}
    # the right door's numbers on the left door: the drive pushes it shut at once
    wrong = _json(capsys, 'predict', '--door', 'human_left', '--theta3', '30', '--gamma', '60')
    assert wrong['cases'][0]['max_opening_deg'] < rc['max_opening_deg']
    grid = _json(capsys, 'predict', '--door', 'human_left', '--grid', '30')
    assert {(c['theta3_deg'], c['gamma_deg']) for c in grid['cases']} == \
        {(t, g) for t in (0, -30, -60, -90) for g in (0, -30, -60, -90)}
    by_pose = {(c['theta3_deg'], c['gamma_deg']): c for c in grid['cases']}
    assert by_pose[(-30, -60)]['max_opening_deg'] == rc['max_opening_deg']


@pytest.mark.parametrize('extra', [['--objective', 'time', '--step', '2'],
                                   ['--as-door-opener', '--speed', '1.0', '--accel', '1.0']],
                         ids=['paper-planner', 'as-door-opener'])
def test_plan_on_the_left_door_negates_the_right_doors_pick(capsys, extra):
    left = _json(capsys, 'plan', '--door', 'human_left', *extra)
    right = _json(capsys, 'plan', '--door', 'human', *extra)
    assert right['theta3_deg'] > 0 and right['gamma_deg'] > 0
    assert (left['theta3_deg'], left['gamma_deg']) == (-right['theta3_deg'], -right['gamma_deg'])
    assert left['max_opening_deg'] == right['max_opening_deg'] and left['success']


def test_plan_as_door_opener_on_the_left_door_is_door_openers_auto_pick(capsys):
    from door_opening_behavior.approach import Pose2D
    from door_opening_behavior.door_estimator import plan_trial

    doc = _json(capsys, 'plan', '--door', 'human_left', '--as-door-opener', '--speed', '1.0',
                '--accel', '1.0')
    plan = plan_trial(K.load_objects()['human_left'], K.load_robot(), Pose2D(1.0, -1.5, 0.0),
                      None, None, speed_mps=1.0, accel_mps2=1.0)
    assert doc['theta3_deg'] == pytest.approx(math.degrees(plan.theta3_0_rad), abs=1e-6)
    assert doc['gamma_deg'] == pytest.approx(math.degrees(plan.gamma_rad), abs=1e-6)


def test_free_space_is_given_in_the_left_doors_own_frame(capsys):
    """A landing on the handle's side of the hinge: +X of a right door, -X of a left one."""
    right = _json(capsys, 'plan', '--door', 'human', '--step', '5',
                  '--free-space=-0.3,0;3,0;3,2.5;-0.3,2.5')
    left = _json(capsys, 'plan', '--door', 'human_left', '--step', '5',
                 '--free-space=0.3,0;-3,0;-3,2.5;0.3,2.5')
    assert right['found'] and left['found'] and left['feasible'] == right['feasible']
    assert (left['theta3_deg'], left['gamma_deg']) == (-right['theta3_deg'], -right['gamma_deg'])
    # the right door's landing is on the left door's hinge side: no room for the base there
    code, out, _ = run(capsys, 'plan', '--door', 'human_left', '--step', '5', '--json',
                       '--free-space=-0.3,0;3,0;3,2.5;-0.3,2.5')
    assert code == 1 and json.loads(out)['found'] is False


def test_map_of_the_left_door_is_over_its_own_angles(capsys, tmp_path):
    code, text, _ = run(capsys, 'map', '--door', 'human_left', '--out',
                        str(tmp_path / 'left.png'), '--step', '5')
    assert code == 0 and (tmp_path / 'left.png').read_bytes()[:4] == b'\x89PNG'
    rows = list(csv.DictReader(open(tmp_path / 'left.csv')))
    assert len(rows) == 19 * 19
    assert {float(r['theta3_deg']) for r in rows} == {-5.0 * i for i in range(19)}
    row = next(r for r in rows if r['theta3_deg'] == '-30.0' and r['gamma_deg'] == '-60.0')
    model = K.model_for(K.load_objects()['human'], K.load_robot().arm)
    assert float(row['max_opening_deg']) == pytest.approx(
        math.degrees(model.predict_straight(math.radians(30), math.radians(60)).max_opening),
        abs=1e-3)
