"""A left-hinged door on the whole simulated stack, judged by the simulator's ground truth.

sim_world builds `human_left` mirrored (handle on the door frame's -X) and spawns the robot at
the paper's grasp pose with the magnet on the plate; door_opener plans the same door with
theta3(0) and gamma `auto`, its door pose set so that its grasp pose is the odom origin. So the
trial needs no approach: it checks what the mirror changes (the arm's grasp angles, the estimate
from odometry, the drive) on real processes talking over the wire protocols.
"""

from __future__ import annotations

import math

import pytest
from stack import FullStack

from door_opening_behavior.approach import Pose2D
from door_opening_behavior.door_estimator import plan_trial
from door_opening_behavior.kinematics import load_objects, load_robot
from rosharness import CONFIG

pytestmark = pytest.mark.system


def test_left_hinged_door_opens_from_the_grasp_pose(procs, probe, tmp_path):
    profile = load_objects(CONFIG / 'doors.yaml')['human_left']
    auto = plan_trial(profile, load_robot(CONFIG / 'robot.yaml'), Pose2D(0.0, 0.0, 0.0),
                      None, None, speed_mps=1.0, accel_mps2=1.0)
    assert auto.theta3_0_rad < 0 and auto.gamma_rad < 0 and auto.predicted_success
    door = auto.grasp_pose.inverse()     # door pose in odom: the grasp pose is the spawn pose
    stack = FullStack(
        procs, probe, tmp_path,
        door_opener={'object_profile': 'human_left', 'door_x_m': door.x_m,
                     'door_y_m': door.y_m, 'door_yaw_rad': door.yaw_rad},
        # sim_world takes the paper's (hinge-relative) angles and mirrors them itself;
        # homing would pull the magnet off the plate
        extra={'sim_world': {'start_mode': 'grasp', 'start_theta3_rad': -auto.theta3_0_rad,
                             'start_gamma_rad': -auto.gamma_rad, 'homed_at_start': True}},
    ).start()
    message = stack.start_trial()
    assert 'planner' in message, message
    t_drive = stack.wait_phase('drive_away', 30.0)
    result = stack.wait_result(30.0)
    assert result['outcome'] == 'success', result
    assert float(result['theta3_0_rad']) == pytest.approx(auto.theta3_0_rad)
    assert float(result['gamma_rad']) == pytest.approx(auto.gamma_rad)

    rows = stack.truth_since(stack.trial_started)
    at_grasp = [pos for t, pos, _ in rows if t < t_drive][-1]
    # the arm held the handle at the plan's (negated) angles: the simulator's own mirror agrees
    for joint in ('base_yaw_joint', 'wrist_yaw_joint'):
        assert at_grasp[joint] == pytest.approx(auto.arm_targets[joint], abs=math.radians(2.0))
    assert at_grasp['wrist_yaw_joint'] < 0
    peak = max(pos['door_hinge'] for _, pos, _ in rows)
    assert peak >= stack.target, f'ground truth peak {math.degrees(peak):.1f} deg'
    crossed = next(t for t, pos, _ in rows if t >= t_drive and pos['door_hinge'] >= stack.target)
    time_to_success = float(result['time_to_success_s'])
    assert crossed - t_drive <= time_to_success + 0.3, (crossed - t_drive, time_to_success)
    print(f'left-hinged human door: drive_away to eq. 9 (ground truth) {crossed - t_drive:.2f} s, '
          f'reported {time_to_success:.2f} s, peak {math.degrees(peak):.1f} deg, estimate '
          f'{result["max_opening_deg"]} deg')
