"""analysis, ROS-free: synthetic trial bags written with TrialWriter (CDR from
rosbags' typestore), then metrics, tables, plots and the sweep table."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from rosbags.typesys import Stores, get_typestore

from atrv_recorder.mcap_writer import TrialWriter
from atrv_trials import analysis
from atrv_trials.cli import main as door_trials

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types


def _cdr(msg, type_name: str) -> bytes:
    return bytes(TS.serialize_cdr(msg, type_name))


def write_bag(path: Path, *, max_rad: float, outcome: dict | None, events=(), close=True,
              theta3_rad=0.0, gamma_rad=0.0, predicted_rad=None,
              swing_after_release_rad=None) -> Path:
    w = TrialWriter(path, chunk_size_bytes=2048, flush_interval_s=0.0)
    for topic, t in (('/sim/ground_truth', 'sensor_msgs/msg/JointState'),
                     ('/door_opening/door_angle', 'std_msgs/msg/Float64'),
                     ('/door_opening/phase', 'std_msgs/msg/String'),
                     ('/sim/events', 'std_msgs/msg/String')):
        w.add_topic(topic, t)
    t0 = 10**18
    w.add_metadata('trial', {'start_time_ns': t0})
    phases = {0: 'approach', 10: 'drive_away', 90: 'release', 99: 'done'}
    for i in range(100):
        t = t0 + i * 50_000_000  # 20 Hz, 5 s
        if i in phases:
            w.write('/door_opening/phase', _cdr(T['std_msgs/msg/String'](data=phases[i]),
                                                'std_msgs/msg/String'), t)
        angle = max_rad * min(1.0, max(0.0, (i - 10) / 60))
        if swing_after_release_rad is not None and i >= 92:   # released at 90: swings on
            angle = swing_after_release_rad
        js = T['sensor_msgs/msg/JointState'](
            header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=0,
                                                                                  nanosec=0),
                                            frame_id=''),
            name=['door_hinge', 'base_yaw_joint', 'wrist_yaw_joint', 'base_x', 'base_y',
                  'base_yaw'],
            # the base drives 0.6 m along +y while the door opens (samples 10 to 70)
            position=np.array([angle, -angle / 2, angle / 3, 0.5,
                               1.0 + 0.01 * (min(max(i, 10), 70) - 10), 1.5708]),
            velocity=np.zeros(0),
            effort=np.zeros(0))
        w.write('/sim/ground_truth', _cdr(js, 'sensor_msgs/msg/JointState'), t)
        w.write('/door_opening/door_angle', _cdr(T['std_msgs/msg/Float64'](data=angle * 0.9),
                                                 'std_msgs/msg/Float64'), t)
    for k, text in enumerate(events):   # during the drive (drive_away is 0.5 s to 4.5 s)
        w.write('/sim/events', _cdr(T['std_msgs/msg/String'](data=text), 'std_msgs/msg/String'),
                t0 + 1_000_000_000 + k)
    if outcome is not None:
        w.add_metadata('outcome', {'theta3_0_rad': theta3_rad, 'gamma_rad': gamma_rad,
                                   **({'predicted_max_opening_rad': predicted_rad}
                                      if predicted_rad is not None else {}), **outcome})
    if close:
        w.close()
    else:
        w.flush()  # as a recorder killed after its last flush leaves it
    return path


def test_metrics_from_ground_truth_and_result(tmp_path):
    bag = write_bag(tmp_path / 'a.mcap', max_rad=math.radians(80),
                    outcome={'outcome': 'success', 'time_to_success_s': '2.25'},
                    events=['collision: door base', 'breakaway: 41.2 N', 'fault: x'],
                    theta3_rad=math.radians(30))
    row = analysis.metrics(analysis.load_trial(bag))
    assert row['outcome'] == 'success'
    assert float(row['max_opening_deg']) == pytest.approx(80.0, abs=0.01)
    assert float(row['max_opening_est_deg']) == pytest.approx(72.0, abs=0.01)
    assert row['time_to_success_s'] == '2.25'
    assert float(row['duration_s']) == pytest.approx(4.95, abs=0.01)
    assert row['theta3_0_deg'] == '30.0' and row['collisions'] == 1 and row['breakaways'] == 1
    assert row['last_phase'] == 'done' and row['complete'] == 'yes'


def test_time_to_success_from_threshold_when_result_lacks_it(tmp_path):
    bag = write_bag(tmp_path / 'b.mcap', max_rad=math.radians(60),
                    outcome={'outcome': 'success', 'success_target_rad': math.radians(30)})
    trial = analysis.load_trial(bag)
    # door reaches 30 of 60 deg half way through the 60-tick ramp: 30 ticks after drive_away
    assert analysis.time_to_success_s(trial, None) == pytest.approx(1.5, abs=0.051)
    assert analysis.time_to_success_s(trial, math.radians(90)) is None


def test_crashed_bag_is_analysed_from_what_survived(tmp_path):
    bag = write_bag(tmp_path / 'c.mcap', max_rad=1.0, outcome=None, close=False)
    row = analysis.metrics(analysis.load_trial(bag))
    assert row['complete'] == 'cut short' and row['outcome'] == 'incomplete'
    assert float(row['max_opening_deg']) == pytest.approx(math.degrees(1.0), abs=0.01)
    footerless = tmp_path / 'footerless.mcap'
    data = bag.read_bytes()
    footerless.write_bytes(data[:len(data) - 100])  # a kill inside a commit's write
    row = analysis.metrics(analysis.load_trial(footerless))
    assert row['complete'] == 'recovered' and row['outcome'] == 'incomplete'


def test_analyze_cli_writes_table_csv_and_one_png_per_figure(tmp_path, capsys):
    bags = [write_bag(tmp_path / f'{n}.mcap', max_rad=r, outcome={'outcome': o})
            for n, r, o in (('t1', 1.2, 'success'), ('t2', 0.3, 'failure'))]
    out = tmp_path / 'report'
    assert door_trials(['analyze', *map(str, bags), '--out', str(out)]) == 0
    printed = capsys.readouterr().out
    assert '| t1.mcap |' in printed and '| failure |' in printed
    lines = (out / 'trials.csv').read_text().splitlines()
    assert len(lines) == 3 and lines[0].startswith('bag,')
    pngs = sorted(p.name for p in out.glob('*.png'))
    assert pngs == ['door_angle_all.png', 't1_angles.png', 't1_key_moments.png',
                    't2_angles.png', 't2_key_moments.png']
    assert all((out / p).read_bytes()[:4] == b'\x89PNG' for p in pngs)
    assert sorted(p.name for p in out.glob('*.gif')) == ['t1_replay.gif', 't2_replay.gif']


def test_sweep_table_compares_the_model_at_the_driven_travel(tmp_path):
    """deviation = simulated - the model's opening after the distance the base really drove;
    short_of_limit = predicted largest - that; collisions and breakaways are marked, and the
    spread is given apart for trials with and without contact."""
    trials, at_travel_deg = [], {}
    for k, (sim_deg, pred_deg, at_deg, outcome, events) in enumerate([
            (80.0, 90.0, 78.0, 'success', []), (40.0, 50.0, 45.0, 'failure',
                                                ['collision: door base']),
            (60.0, 70.0, 60.0, 'success', ['breakaway: 50 N'])]):
        bag = write_bag(tmp_path / f's{k}.mcap', max_rad=math.radians(sim_deg),
                        outcome={'outcome': outcome}, events=events,
                        gamma_rad=math.radians(30 * k), predicted_rad=math.radians(pred_deg))
        trials.append(analysis.load_trial(bag))
        at_travel_deg[30 * k] = at_deg
    travels = []

    def opening_after(theta3_0, gamma, travel_m):
        travels.append(travel_m)
        return math.radians(at_travel_deg[round(math.degrees(gamma))])
    model = analysis.ModelReference(math.radians(75.5), {}, {}, opening_after)
    rows = analysis.sweep_rows(trials, model)
    assert travels == [pytest.approx(0.6, abs=1e-6)] * 3    # base_y 1.0 -> 1.6 m in the bag
    assert [r['travel_m'] for r in rows] == ['0.600'] * 3
    assert [r['deviation_deg'] for r in rows] == ['2.00', '-5.00', '0.00']
    assert [r['short_of_limit_deg'] for r in rows] == ['12.00', '5.00', '10.00']
    assert [r['events'] for r in rows] == ['', 'C', 'B']
    text = analysis.sweep_markdown('human_door', trials, model=model)
    assert 'door_trials sweep --door human_door' in text
    assert 'deviation, 1 driven trials without contact: max |deviation| 2.00 deg, std 0.00 deg' \
        in text
    assert 'deviation, 1 driven trials with contact (C): max |deviation| 5.00 deg' in text
    assert '1 trial(s) with a breakaway (B) left out of the deviation' in text
    assert 'short of the kinematic limit: 5.00 to 12.00 deg' in text
    assert 'behaviour outcome, straight: 2 of 3 trials run succeeded' in text
    # without the model there is nothing to compare against: no deviation, no made-up figure
    assert all(r['deviation_deg'] == '' for r in analysis.sweep_rows(trials))


def test_sweep_takes_the_largest_opening_while_driving_not_the_free_swing_after(tmp_path):
    bag = write_bag(tmp_path / 'swing.mcap', max_rad=math.radians(60.0),
                    outcome={'outcome': 'failure'}, swing_after_release_rad=math.radians(100.0))
    trial = analysis.load_trial(bag)
    assert analysis.metrics(trial)['max_opening_deg'] == '100.00'   # the door's own maximum
    row = analysis.sweep_rows([trial])[0]
    assert row['simulated_deg'] == '60.00' and row['travel_m'] == '0.600'


def test_sweep_table_sets_the_model_verdicts_beside_the_simulated_opening(tmp_path):
    """With the success opening out of the behaviour's reach, `reached_success` is judged on
    the simulated largest opening against the object's own success opening; a refused pose is
    a row that says why."""
    trials = []
    for k, sim_deg in enumerate((80.0, 70.0)):
        bag = write_bag(tmp_path / f'm{k}.mcap', max_rad=math.radians(sim_deg),
                        outcome={'outcome': 'failure'}, gamma_rad=math.radians(30 * k),
                        predicted_rad=math.radians(sim_deg + 1.0))
        trials.append(analysis.load_trial(bag))
    refused = analysis.NotRun(0.0, math.radians(90.0), 'cannot be reached: no room to turn')
    model = analysis.ModelReference(
        math.radians(75.5), straight={(0, 0): True, (0, 30): False, (0, 90): True},
        corrected={(0, 0): True, (0, 30): True, (0, 90): True})
    rows = analysis.sweep_rows([*trials, refused], model)
    assert [r['reached_success'] for r in rows] == ['yes', 'no', '']
    assert [r['model_straight'] for r in rows] == ['yes', 'no', 'yes']
    assert [r['model_corrected'] for r in rows] == ['yes', 'yes', 'yes']
    assert rows[2]['outcome'] == 'not run' and 'no room to turn' in rows[2]['note']
    assert (rows[2]['theta3_0_deg'], rows[2]['gamma_deg'], rows[2]['bag']) == ('0.0', '90.0', '')
    text = analysis.sweep_markdown('human', [*trials, refused],
                                   command='door_trials sweep --door human '
                                   '-p door_opener:success_target:=2.2', model=model)
    assert 'Generated by `door_trials sweep --door human -p door_opener:success_target:=2.2`' \
        in text
    assert ('reached the success opening (75.5 deg): simulated 1 of 3; kinematic model: '
            'straight 2 of 3, course-corrected 3 of 3') in text
    assert 'not run: 1 of 3 poses' in text
    assert 'behaviour outcome, straight: 0 of 2 trials run succeeded' in text


def test_sweep_model_reference_covers_the_paper_grid_and_matches_the_documented_counts():
    from atrv_trials.cli_trials import model_reference, sweep_object
    from door_opening_behavior import kinematics

    profile, robot = sweep_object('human', {})
    ref = model_reference(profile, kinematics.model_for(profile, robot.arm), robot)
    grid = {(t, g) for t in (0, 30, 60, 90) for g in (0, 30, 60, 90)}
    assert set(ref.straight) == grid and set(ref.corrected) == grid
    assert math.degrees(ref.success_opening) == pytest.approx(75.5, abs=0.3)  # eq. 9
    # docs/kinematics.md: human door, straight 7, corrected 14; under the guards 7 of the 9
    # poses the base can reach (not 0/0 and 30/0)
    assert sum(ref.straight.values()) == 7 and sum(ref.corrected.values()) == 14
    assert len(ref.guarded) == 9 and sum(ref.guarded.values()) == 7
    assert not ref.guarded[(0, 0)] and not ref.guarded[(30, 0)]
    # the straight-drive opening: closed at the grasp, the predicted largest at the limit
    model = kinematics.model_for('human')
    pred = model.predict_straight(math.radians(30), math.radians(60))
    assert ref.opening_after(math.radians(30), math.radians(60), 0.0) == pytest.approx(0.0)
    assert ref.opening_after(math.radians(30), math.radians(60), pred.travel_m) == \
        pytest.approx(pred.max_opening, abs=1e-6)


def test_sweep_model_reference_of_the_left_door_is_keyed_by_its_own_angles():
    """door_opener reports a left door's poses negated; the model's verdicts line up there."""
    from atrv_trials.cli_trials import model_reference, sweep_object
    from door_opening_behavior.kinematics import model_for

    refs = {}
    for name in ('human', 'human_left'):
        profile, robot = sweep_object(name, {})
        refs[name] = model_reference(profile, model_for(profile, robot.arm), robot,
                                     guarded=False)
    right, left = refs['human'], refs['human_left']
    assert left.straight == {(-t or 0, -g or 0): ok for (t, g), ok in right.straight.items()}
    assert left.corrected == {(-t or 0, -g or 0): ok for (t, g), ok in right.corrected.items()}
    t3, g = math.radians(30), math.radians(60)
    assert left.opening_after(-t3, -g, 0.8) == pytest.approx(right.opening_after(t3, g, 0.8))
    assert left.opening_after(t3, g, 0.8) != pytest.approx(right.opening_after(t3, g, 0.8))


def test_sweep_command_regenerates_without_run_local_paths():
    from atrv_trials.cli import build_parser
    from atrv_trials.cli_trials import sweep_command

    args = build_parser().parse_args(
        ['sweep', '--door', 'human', '--out', '/tmp/x', '--table', 'docs/s.md',
         '-p', 'door_opener:success_target:=2.2'])
    assert sweep_command(args) == ('door_trials sweep --door human '
                                   '-p door_opener:success_target:=2.2')


def test_sweep_tabulate_rebuilds_the_table_from_earlier_bags_without_running(tmp_path, capsys):
    bags = tmp_path / 'sweep'
    bags.mkdir()
    write_bag(bags / 'a.mcap', max_rad=math.radians(26.0), outcome={'outcome': 'failure'},
              predicted_rad=math.radians(38.2))     # theta3 0, gamma 0
    table = tmp_path / 'table.md'
    assert door_trials(['sweep', '--door', 'human', '--tabulate', str(bags),
                        '--table', str(table)]) == 0
    text = table.read_text()
    assert '| 0.0 | 0.0 |  | 38.20 |' in text and 'a.mcap' in text
    assert text.count('no bag for this pose') == 8            # reachable, not in the folder
    assert text.count('cannot be reached') == 7               # as a real sweep would say
    assert (bags / 'sweep-human.csv').is_file()
    printed = capsys.readouterr().out
    assert '[straight-t0-g0] pose 1 of 16, ' in printed and 'pose 16 of 16' in printed
    with Image.open(bags / 'sweep-human.png') as sheet:     # 4 x 4 panels, one per pose
        assert sheet.size[0] > 500 and 0.8 < sheet.size[0] / sheet.size[1] < 1.25


def test_sweep_rows_show_the_largest_magnet_force_the_simulator_reported(tmp_path):
    """The peak of each grasp comes with its release, a breakaway's force with the breakaway;
    the row shows the largest, and a bag without either leaves the cell empty."""
    held = write_bag(tmp_path / 'held.mcap', max_rad=1.0, outcome={'outcome': 'success'},
                     events=['grasp: attached gap 0.4 mm', 'grasp: released (peak 42.5 N 1.20 Nm)'])
    torn = write_bag(tmp_path / 'torn.mcap', max_rad=1.0, outcome={'outcome': 'aborted'},
                     events=['grasp: released (peak 12.0 N 0.10 Nm)', 'breakaway: 151.5 N 3.20 Nm'])
    quiet = write_bag(tmp_path / 'quiet.mcap', max_rad=1.0, outcome={'outcome': 'failure'})
    rows = analysis.sweep_rows([analysis.load_trial(b) for b in (held, torn, quiet)])
    assert [r['peak_force_n'] for r in rows] == ['42.5', '151.5', '']
    text = analysis.sweep_markdown('human', [analysis.load_trial(b) for b in (held, torn)])
    assert '- peak magnet force: 42.5 to 151.5 N, 42.5 to 42.5 N without a breakaway' in text


def test_sweep_command_names_a_corrected_only_sweep():
    from atrv_trials.cli import build_parser
    from atrv_trials.cli_trials import sweep_command

    args = build_parser().parse_args(['sweep', '--door', 'human', '--corrected-only'])
    assert sweep_command(args) == 'door_trials sweep --door human --corrected-only'
    args = build_parser().parse_args(['sweep', '--door', 'human', '--auto-course'])
    assert sweep_command(args) == 'door_trials sweep --door human --auto-course'


def test_sweep_command_names_a_sweep_from_the_grasp():
    from atrv_trials.cli import build_parser
    from atrv_trials.cli_trials import sweep_command

    args = build_parser().parse_args(['sweep', '--door', 'cage', '--corrected-only',
                                      '--from-grasp'])
    assert sweep_command(args) == 'door_trials sweep --door cage --corrected-only --from-grasp'


def test_a_robot_placed_at_the_grasp_is_spawned_on_the_handle_and_homed():
    from atrv_trials.trial_stack import sim_at_grasp

    assert sim_at_grasp(0.5, 1.0) == {'sim_world': {
        'start_mode': 'grasp', 'start_theta3_rad': 0.5, 'start_gamma_rad': 1.0,
        'homed_at_start': True}}


def test_a_trial_driven_off_a_stretched_arm_keys_to_the_asked_pose(tmp_path):
    """door_opener plans theta3_0 0 a little bent (asked_theta3_0_rad): the sweep's row stays
    the asked pose, its model verdicts with it, while the model's opening after the travel is
    the driven pose's, and the note says which that was."""
    driven = math.radians(23.2)
    bag = write_bag(tmp_path / 'bent.mcap', max_rad=math.radians(80.0), theta3_rad=driven,
                    gamma_rad=math.radians(30.0),
                    outcome={'outcome': 'success', 'asked_theta3_0_rad': '0.0'})
    trial = analysis.load_trial(bag)
    assert analysis.trial_pose(trial) == (0.0, pytest.approx(math.radians(30.0)))
    assert analysis.trial_pose(trial, as_driven=True)[0] == pytest.approx(driven)
    asked_at = []

    def opening_after(theta3_0, gamma, travel_m):
        asked_at.append(theta3_0)
        return math.radians(70.0)
    model = analysis.ModelReference(math.radians(75.5), {(0, 30): False}, {(0, 30): True},
                                    opening_after, guarded={(0, 30): True})
    row = analysis.sweep_rows([trial], model)[0]
    assert (row['theta3_0_deg'], row['gamma_deg']) == ('0.0', '30.0')
    assert (row['model_straight'], row['model_corrected'], row['model_guarded']) == \
        ('no', 'yes', 'yes')
    assert asked_at == [pytest.approx(driven)]
    assert 'driven from theta3_0 23.2 deg' in row['note']


@pytest.mark.parametrize('strategy,parameter,expected', [
    ('course_correction', 'auto', True), ('straight', 'auto', False),
    ('', 'true', True), ('', 'false', False), ('', 'auto', None)])
def test_whether_a_trial_was_course_corrected_is_the_results_drive_strategy(
        tmp_path, strategy, parameter, expected):
    """door_opener's course_correction auto says nothing by itself (the profile chooses), so
    the result's drive strategy decides; bags from before it was recorded have the boolean."""
    path = tmp_path / 'a.mcap'
    write_bag(path, max_rad=math.radians(80.0), outcome={
        'outcome': 'success', **({'drive_strategy': strategy} if strategy else {})})
    trial = analysis.load_trial(path)
    trial.metadata['parameters:/door_opener'] = {'course_correction': parameter}
    assert analysis.trial_course_correction(trial) is expected


def test_a_sweep_that_begins_with_poses_not_run_keeps_the_trials_column_order(tmp_path):
    trial = analysis.load_trial(write_bag(tmp_path / 'a.mcap', max_rad=math.radians(80.0),
                                          outcome={'outcome': 'success'}))
    refused = analysis.NotRun(0.0, 0.0, 'refused', True)
    first = analysis.markdown_table(analysis.sweep_rows([trial]))
    mixed = analysis.markdown_table(analysis.sweep_rows([refused, trial]))
    assert mixed.splitlines()[0] == first.splitlines()[0]
