"""The door_opener node as a real process, against stand-ins for its drivers.

`door_opener_standins.StandInDrivers` offers the drivers' real ROS interface from this test
process (real services and topics over DDS), so the node's own wiring is tested alone; the
full-stack acceptance tests go through `tests/stack.py`.
"""

import math
import time

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from door_opener_standins import StandInDrivers, at_grasp, near_grasp, opener_params_file, start
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger

from door_opening_behavior.conversions import status_values
from rosharness import latched_qos, wait_until

pytestmark = pytest.mark.system

def bring_up(procs, probe, tmp_path, start_pose, **overrides):
    drivers = StandInDrivers(probe.node, start_pose.x_m, start_pose.y_m, start_pose.yaw_rad)
    procs.start('door_opening_behavior', 'door_opener', params_file=opener_params_file(
        tmp_path, **overrides))
    phases = probe.subscribe('/door_opening/phase', String, latched_qos())
    results = probe.subscribe('/door_opening/result', DiagnosticStatus, latched_qos())
    angles = probe.subscribe('/door_opening/door_angle', Float64)
    phases.wait_for(lambda m: m.data == 'idle', 20.0, 'phase idle')
    return drivers, phases, results, angles


def test_human_door_auto_succeeds_and_leaves_robot_safe(procs, probe, tmp_path):
    pose, plan = near_grasp()
    drivers, phases, results, angles = bring_up(procs, probe, tmp_path, pose)
    t0 = time.monotonic()
    start(probe)
    msg = results.wait_for(lambda m: True, 40.0, 'result')
    kv = status_values(msg)
    assert kv['outcome'] == 'success', kv
    assert 0.5 < float(kv['time_to_success_s']) <= 2.0
    assert float(kv['max_opening_rad']) >= plan.success_target
    assert kv['planned_by'].startswith('planner')
    seen = [m.data for m in phases.since(t0)]
    order = ['approach', 'position_arm', 'grasp', 'disengage', 'drive_away', 'release',
             'reengage', 'done']
    assert [p for p in seen if p in order] == order
    ests = [m.data for m in angles.since(t0)]
    assert ests and max(ests) >= plan.success_target and min(ests) >= -0.05
    assert drivers.last_cmd() == (0.0, 0.0)
    assert drivers.clutch_engaged and not drivers.magnet
    assert ('gripper', True) in drivers.calls and drivers.calls[-1] == ('clutch', True)


def test_teleop_and_e_stop_during_drive_away_abort_and_stop(procs, probe, tmp_path):
    pose, _ = at_grasp()
    drivers, phases, results, _ = bring_up(procs, probe, tmp_path, pose,
                                           drive_speed_mps=0.2, drive_accel_mps2=0.2)
    # -- teleop takes over mid drive-away
    t0 = time.monotonic()
    start(probe)
    t_drive = phases.wait_for_stamped(lambda m: m.data == 'drive_away', 30.0, 'drive_away',
                                      after=t0)[0]
    wait_until(lambda: drivers.nonzero_after(t_drive), 5.0, 'the drive commanding motion')
    drivers.teleop = True
    t_teleop = time.monotonic()
    msg = results.wait_for(lambda m: True, 20.0, 'result after teleop', after=t_teleop)
    kv = status_values(msg)
    assert kv['outcome'] == 'aborted' and 'teleop' in kv['reason'], kv
    assert kv['aborted_in'] == 'drive_away'
    late = [c for c in drivers.nonzero_after(t_teleop + 0.1)]
    assert late == [], 'no motion commanded after teleop took over'
    assert drivers.clutch_engaged and not drivers.magnet
    drivers.teleop = False

    # -- e-stop mid drive-away: commands stop within 0.3 s
    with drivers.lock:
        drivers.x, drivers.y, drivers.yaw = pose.x_m, pose.y_m, pose.yaw_rad
    t1 = time.monotonic()
    start(probe)
    t_drive = phases.wait_for_stamped(lambda m: m.data == 'drive_away', 30.0, 'drive_away',
                                      after=t1)[0]
    wait_until(lambda: drivers.nonzero_after(t_drive), 5.0, 'the drive commanding motion')
    drivers.set_e_stop(True)
    t_stop = time.monotonic()
    phases.wait_for(lambda m: m.data == 'aborted', 2.0, 'aborted', after=t_stop)
    msg = results.wait_for(lambda m: True, 20.0, 'result after e-stop', after=t_stop)
    kv = status_values(msg)
    assert kv['outcome'] == 'aborted' and 'e-stop' in kv['reason'], kv
    assert drivers.nonzero_after(t_stop + 0.3) == []
    assert drivers.last_cmd() == (0.0, 0.0)
    # A new start is refused while the e-stop latches.
    reply = probe.call('/door_opening/start', Trigger)
    assert not reply.success and 'e-stop' in reply.message
    drivers.set_e_stop(False)


def test_predicted_failure_reports_failure_and_ends_engaged(procs, probe, tmp_path):
    theta3, gamma = math.pi / 2, 0.0
    pose, plan = at_grasp(theta3, gamma)
    assert not plan.predicted_success
    # the straight drive's failure: auto would course-correct this pose (its guarded model
    # opens it), so it is pinned off
    drivers, _, results, _ = bring_up(procs, probe, tmp_path, pose, theta3_0=str(theta3),
                                      gamma=str(gamma), course_correction='false')
    start(probe)
    kv = status_values(results.wait_for(lambda m: True, 40.0, 'result'))
    assert kv['outcome'] == 'failure' and 'kinematic limit' in kv['reason'], kv
    assert kv['drive_strategy'] == 'straight', kv
    assert kv['predicted_success'] == 'false' and kv['time_to_success_s'] == ''
    assert drivers.last_cmd() == (0.0, 0.0) and drivers.clutch_engaged


def test_abort_service_and_failed_reengage_are_reported(procs, probe, tmp_path):
    pose, _ = at_grasp()
    drivers, phases, results, _ = bring_up(procs, probe, tmp_path, pose,
                                           abort_cleanup_timeout_s=1.5)
    t0 = time.monotonic()
    start(probe)
    phases.wait_for(lambda m: m.data == 'disengage', 30.0, 'disengage', after=t0)
    drivers.refuse_reengage = True
    reply = probe.call('/door_opening/abort', Trigger)
    assert reply.success
    kv = status_values(results.wait_for(lambda m: True, 20.0, 'result', after=t0))
    assert kv['outcome'] == 'aborted' and 'abort requested' in kv['reason']
    assert 'clutches not re-engaged' in kv['unresolved'] and 'lock angle' in kv['unresolved']
    assert drivers.last_cmd() == (0.0, 0.0) and not drivers.magnet


def test_abort_with_nothing_to_undo_still_publishes_its_result(procs, probe, tmp_path):
    """Aborted in the approach (nothing grasped, clutches engaged, no request in flight), the
    clean-up is over inside the abort service's own callback; the result must still go out,
    or the recorder and door_trials wait for it in vain."""
    pose, _ = near_grasp(ahead_m=-3.0, side_m=0.1, turn_rad=0.2)   # a loop: seconds of approach
    drivers, phases, results, _ = bring_up(procs, probe, tmp_path, pose)
    t0 = time.monotonic()
    start(probe)
    phases.wait_for(lambda m: m.data == 'approach', 30.0, 'approach', after=t0)
    t_abort = time.monotonic()
    assert probe.call('/door_opening/abort', Trigger).success
    kv = status_values(results.wait_for(lambda m: True, 5.0, 'result', after=t_abort))
    assert kv['outcome'] == 'aborted' and kv['aborted_in'] == 'approach', kv
    assert 'abort requested' in kv['reason']
    assert drivers.last_cmd() == (0.0, 0.0) and drivers.clutch_engaged


@pytest.mark.parametrize('override,name', [({'drive_speed_mps': 2.0}, 'drive_speed_mps'),
                                           ({'gamma': 'sideways'}, 'gamma'),
                                           ({'object_profile': 'window'}, 'object_profile'),
                                           ({'no_such_param': 1}, 'no_such_param')])
def test_bad_parameters_fail_with_the_parameter_named(procs, tmp_path, override, name):
    proc = procs.start('door_opening_behavior', 'door_opener',
                       params_file=opener_params_file(tmp_path, **override))
    wait_until(lambda: not proc.alive(), 20.0, 'door_opener to refuse its parameters')
    assert proc.popen.returncode != 0
    assert name in proc.log()


def test_a_stretched_arm_pose_is_driven_bent_and_the_result_keeps_the_asked_one(procs, probe,
                                                                                 tmp_path):
    """theta3_0 0 is planned min_reach_slack_m inside the arm's reach (door_estimator); the
    node's plan made at start-up and the one made on the start request agree, and the result
    names both angles, so a sweep can file the trial under the pose it asked for."""
    from door_opener_standins import DOOR

    from atrv_common.profiles import load_objects
    from door_opening_behavior.door_estimator import plan_trial
    from door_opening_behavior.kinematics import load_robot
    from rosharness import CONFIG

    gamma = math.radians(30.0)
    plan = plan_trial(load_objects(CONFIG / 'doors.yaml')['human'],
                      load_robot(CONFIG / 'robot.yaml'), DOOR, 0.0, gamma, speed_mps=1.0,
                      accel_mps2=1.0, min_reach_slack_m=0.008)
    assert plan.asked_theta3_0_rad == 0.0 and plan.theta3_0_rad > math.radians(20.0)
    _, _, results, _ = bring_up(procs, probe, tmp_path, plan.grasp_pose, theta3_0='0.0',
                                gamma=repr(gamma), min_reach_slack_m=0.008)
    start(probe)
    kv = status_values(results.wait_for(lambda m: True, 40.0, 'result'))
    assert float(kv['asked_theta3_0_rad']) == 0.0, kv
    assert float(kv['theta3_0_rad']) == pytest.approx(plan.theta3_0_rad), kv
    assert 'asked, planned at 23.2 deg' in kv['planned_by'], kv
