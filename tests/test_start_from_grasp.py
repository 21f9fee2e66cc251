"""The operator's start on the whole simulated stack: the robot placed with the magnet on the
handle plate (sim_world's grasp start, the magnet still off), door_opener given a door pose
that is deliberately wrong, and `/door_opening/start_from_grasp` (std_srvs/Trigger).

door_opener must infer the door from the arm alone: judged by the simulator's ground truth
(the door it found, the door it opened), and by a grasp whose straight drive is predicted to
fall short being refused with the robot left as it was.
"""

from __future__ import annotations

import math
import re
import time

import pytest
from stack import FROM_GRASP, FROM_GRASP_NOT_READY, FullStack, placed_at_grasp

from door_opening_behavior.approach import Pose2D
from door_opening_behavior.kinematics import load_objects, load_robot, model_for
from rosharness import CONFIG

pytestmark = pytest.mark.system

# the hinge is nowhere near here: the grasp start must not use door_x_m / door_y_m / door_yaw_rad
WRONG_DOOR = {'door_x_m': 3.0, 'door_y_m': 2.0, 'door_yaw_rad': 2.5}
ROBOT_DRIVE = {'drive_speed_mps': 0.5, 'drive_accel_mps2': 0.7}    # hardware.yaml's
DOOR_IN_TEXT = re.compile(r'door inferred at x (-?[\d.]+) m, y (-?[\d.]+) m, yaw (-?[\d.]+) deg')


def placed(procs, probe, tmp_path, theta3_deg: float, gamma_deg: float) -> FullStack:
    """The stack with the robot where an operator left it: magnet flush on the human door's
    plate at the paper's theta3(0) / gamma, magnet off."""
    return FullStack(
        procs, probe, tmp_path,
        door_opener={'object_profile': 'human', **WRONG_DOOR, **ROBOT_DRIVE},
        extra=placed_at_grasp(math.radians(theta3_deg), math.radians(gamma_deg)),
    ).start()


def base_in_door(stack: FullStack) -> Pose2D:
    """base_link in the door frame now (ground truth; sim_world's frame is the door's)."""
    msg = stack.truth.wait_for(lambda m: True, 5.0, 'ground truth', after=time.monotonic())
    pos = dict(zip(msg.name, msg.position))
    return Pose2D(pos['base_x'], pos['base_y'], pos['base_yaw'])


def test_the_operators_grasp_opens_the_human_door(procs, probe, tmp_path):
    stack = placed(procs, probe, tmp_path, 30.0, 60.0)
    spawn = base_in_door(stack)
    ok, message = stack.call_start(FROM_GRASP, FROM_GRASP_NOT_READY)
    assert ok and message.startswith('trial started from the grasp'), message
    result = stack.wait_result(30.0)
    assert result['outcome'] == 'success', result
    assert result['started_from'] == 'grasp' and result['planned_by'].startswith('operator')
    assert float(result['max_opening_deg']) >= math.degrees(stack.target), result
    assert float(result['theta3_0_rad']) == pytest.approx(math.radians(30.0), abs=0.01)
    assert float(result['gamma_rad']) == pytest.approx(math.radians(60.0), abs=0.01)

    # the door it inferred is the real one: odom starts at the spawn pose, so the hinge in odom
    # is the spawn pose's inverse
    x, y, yaw = (float(v) for v in DOOR_IN_TEXT.search(result['planned_by']).groups())
    truth = spawn.inverse()
    assert math.hypot(x - truth.x_m, y - truth.y_m) < 0.01, (x, y, truth)
    assert abs(math.remainder(math.radians(yaw) - truth.yaw_rad, math.tau)) < math.radians(0.5)

    phases = [m.data for m in stack.phases.since(stack.trial_started) if m.data != 'idle']
    assert phases == ['grasp', 'disengage', 'drive_away', 'release', 'reengage', 'done']
    rows = stack.truth_since(stack.trial_started)
    peak = max(pos['door_hinge'] for _, pos, _ in rows)
    assert peak >= stack.target, f'ground truth peak {math.degrees(peak):.1f} deg'
    crossed = next(t for t, pos, _ in rows if pos['door_hinge'] >= stack.target)
    print(f'from the grasp: service call to the eq. 9 angle (ground truth) '
          f'{crossed - stack.trial_started:.2f} s, drive_away to success '
          f'{float(result["time_to_success_s"]):.2f} s, peak {math.degrees(peak):.1f} deg, '
          f'estimate {result["max_opening_deg"]} deg, door inferred {x:.3f} {y:.3f} {yaw:.2f} '
          f'vs true {truth.x_m:.3f} {truth.y_m:.3f} {math.degrees(truth.yaw_rad):.2f}')


def test_a_grasp_whose_drive_falls_short_is_refused_and_nothing_moves(procs, probe, tmp_path):
    model = model_for(load_objects(CONFIG / 'doors.yaml')['human'],
                      load_robot(CONFIG / 'robot.yaml').arm)
    predicted = model.predict_straight(0.0, 0.0)
    assert not predicted.success            # the kinematics: 38 deg, the arm stretched
    stack = placed(procs, probe, tmp_path, 0.0, 0.0)
    before = base_in_door(stack)
    ok, message = stack.call_start(FROM_GRASP, FROM_GRASP_NOT_READY)
    assert not ok, message
    assert f'predicted to open {math.degrees(predicted.max_opening):.1f} deg' in message, message
    assert 'not started' in message and 'would succeed' in message, message

    t_refused = time.monotonic()
    odom_then = stack.odom.wait_for(lambda m: True, 5.0, '/odom after the refusal',
                                    after=t_refused).pose.pose.position
    stack.odom.wait_for(lambda m: True, 5.0, '/odom a second later', after=t_refused + 1.0)
    odom_now = stack.odom.latest().pose.pose.position
    assert math.hypot(odom_now.x - odom_then.x, odom_now.y - odom_then.y) < 0.001
    after = base_in_door(stack)
    assert before.distance_to(after) < 0.001
    assert stack.engaged.latest().data is True
    assert stack.phases.latest().data == 'idle' and stack.results.latest() is None
    print(f'refused: {message}')
