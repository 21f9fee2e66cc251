"""Trials on one stack across base_bridge lifecycle reconfigures, which restart odometry at zero.

sim_world spawns the robot at the paper's grasp pose of the human door and door_opener's door
pose makes that pose the odom origin (as tests/test_left_hinge.py). The door estimate and the
drive-away work on the base motion since the grasp, so they are indifferent to where the odom
origin lies; the approach is not: `/door_opening/start` goes to the grasp pose that `door_x_m`,
`door_y_m`, `door_yaw_rad` give in odom. So:

1. a trial succeeds;
2. `/sim/reset` puts the world back (robot at the spawn pose, door shut), then a reconfigure
   restarts odom at zero there, where door_opener's door pose was measured: the second trial
   succeeds;
3. a reconfigure where the second trial left the robot restarts odom at zero *there*: the door
   pose is now stale. door_opener neither refuses nor re-derives the door: it believes the robot
   stands at the grasp pose, does not drive, and grasps at the air; only the grasp-contact
   sensor stops that trial.
"""

from __future__ import annotations

import math
import time

import pytest
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from nav_msgs.msg import Odometry
from stack import FullStack
from std_srvs.srv import Trigger

from atrv_common.profiles import load_objects
from door_opening_behavior.approach import Pose2D
from door_opening_behavior.door_estimator import plan_trial
from door_opening_behavior.kinematics import load_robot
from rosharness import CONFIG

pytestmark = pytest.mark.system

RECONFIGURE = (Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_CLEANUP,
               Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE)


def reconfigure_base_bridge(stack: FullStack) -> Odometry:
    """deactivate -> cleanup -> configure -> activate; the first /odom after it."""
    for transition in RECONFIGURE:
        req = ChangeState.Request()
        req.transition = Transition(id=transition)
        reply = stack.probe.call('/base_bridge/change_state', ChangeState, req, timeout_s=10)
        assert reply.success, f'base_bridge transition {transition} refused'
    return stack.odom.wait_for(lambda m: True, 10.0, '/odom after the reconfigure',
                               after=time.monotonic())


def odom_distance_m(msg: Odometry) -> float:
    return math.hypot(msg.pose.pose.position.x, msg.pose.pose.position.y)


def base_travel_m(stack: FullStack, since: float) -> float:
    """How far the base (ground truth) got from where it stood at `since`."""
    rows = stack.truth_since(since)
    x0, y0 = rows[0][1]['base_x'], rows[0][1]['base_y']
    return max(math.hypot(pos['base_x'] - x0, pos['base_y'] - y0) for _, pos, _ in rows)


def test_trials_across_base_bridge_reconfigures(procs, probe, tmp_path):
    auto = plan_trial(load_objects(CONFIG / 'doors.yaml')['human'],
                      load_robot(CONFIG / 'robot.yaml'), Pose2D(0.0, 0.0, 0.0), None, None,
                      speed_mps=1.0, accel_mps2=1.0)
    door = auto.grasp_pose.inverse()     # door pose in odom: the grasp pose is the spawn pose
    stack = FullStack(
        procs, probe, tmp_path,
        # no grasp search: the stale trial's grasp fails without sweeping the arm through air
        door_opener={'object_profile': 'human', 'door_x_m': door.x_m, 'door_y_m': door.y_m,
                     'door_yaw_rad': door.yaw_rad, 'grasp_search_along_m': 0.0},
        # homing would pull the magnet off the plate
        extra={'sim_world': {'start_mode': 'grasp', 'start_theta3_rad': auto.theta3_0_rad,
                             'start_gamma_rad': auto.gamma_rad, 'homed_at_start': True}},
    ).start()

    first = stack.run_trial(60.0)
    assert first['outcome'] == 'success', first

    # 2. world back to the spawn pose, then odom restarted there: the door pose holds again
    assert probe.call('/sim/reset', Trigger, timeout_s=10).success
    t_reset = time.monotonic()
    stack.truth.wait_for(lambda m: abs(dict(zip(m.name, m.position))['door_hinge']) < 0.01,
                         10.0, 'the door shut after /sim/reset', after=t_reset)
    restarted = reconfigure_base_bridge(stack)
    assert odom_distance_m(restarted) < 0.005, restarted.pose.pose
    second = stack.run_trial(60.0)
    assert second['outcome'] == 'success', second
    assert stack.truth_max('door_hinge') >= stack.target

    # 3. odom restarted away from the door: the normal start trusts the stale door pose
    stale = reconfigure_base_bridge(stack)
    assert odom_distance_m(stale) < 0.005, stale.pose.pose
    t_stale = time.monotonic()
    message = stack.start_trial()
    assert message.startswith('trial started'), message
    third = stack.wait_result(30.0)
    seen = [m.data for _, m in stack.phases.stamped_since(stack.trial_started)]
    assert third['outcome'] == 'aborted', third
    assert 'grasp failed' in third['reason'], third
    assert 'grasp' in seen and 'drive_away' not in seen, seen
    assert base_travel_m(stack, t_stale) < 0.02     # it believed it stood at the grasp pose
    print(f"stale door pose after a reconfigure: phases {' -> '.join(seen)}; "
          f"reason: {third['reason']}")
