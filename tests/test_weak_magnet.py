"""Weak magnet on the full simulated stack: breakaway during drive_away.

sim_world (MuJoCo) + arm_driver + base_bridge + door_opener, real processes. With
`/sim/fault/weak_magnet` switched on as the drive-away begins, the magnet's weld tears off the
handle plate once the door resists; the clutch pins stay retracted (solenoids energised) and
/joint_states is NaN for the free joints, so only the grasp-contact sensor (Firmata D4 ->
/arm/gripper/attached) can tell. The fault waits for the drive-away because a magnet weak from
the start (15 N at 10 %) can already tear off under the attach transient, and that abort comes
in the grasp or disengage phase instead (test_sequencer.py's
test_grasp_lost_while_disengaging_aborts_before_driving covers that path). The trial must
abort with the breakaway as its reason, never report success, and end with the base stopped
and the clutches re-engaged.

Two ways in: `FullStack` (tests/stack.py: the whole trial from the spawn pose, approach
included), and a stack spawned at the paper's grasp pose (magnet already on the plate; the
door_opener's door pose is set so its grasp pose is the odom origin), which does not depend on
the approach reaching the handle and runs the planner's (theta3, gamma) for the human door.
"""

from __future__ import annotations

import math
import time

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticStatus
from sensor_msgs.msg import JointState
from stack import FullStack
from std_msgs.msg import Bool, String
from std_srvs.srv import SetBool, Trigger

from atrv_common.profiles import load_objects
from door_opening_behavior.approach import Pose2D
from door_opening_behavior.conversions import status_values
from door_opening_behavior.door_estimator import plan_trial
from door_opening_behavior.kinematics import load_robot
from rosharness import CONFIG, latched_qos, wait_until

pytestmark = pytest.mark.system


def _truth(msg) -> dict[str, tuple[float, float]]:
    vel = list(msg.velocity) if len(msg.velocity) == len(msg.name) else [math.nan] * len(msg.name)
    return {n: (p, v) for n, p, v in zip(msg.name, msg.position, vel)}


def weak_magnet_on(probe) -> None:
    reply = probe.call('/sim/fault/weak_magnet', SetBool, SetBool.Request(data=True),
                       timeout_s=10, resend_s=3.0)
    assert reply.success, reply.message


def weaken_at_drive_away(probe, phases, t_start: float) -> None:
    """The fault on once door_opener enters drive_away (an earlier abort fails here, with
    door_opener's phase)."""
    msg = phases.wait_for(lambda m: m.data in ('drive_away', 'aborted'), 60.0,
                          'phase drive_away', after=t_start)
    assert msg.data == 'drive_away', 'aborted before the drive-away'
    weak_magnet_on(probe)


def assert_breakaway_abort_and_safe_end(result, *, t_start, truth, events, attached,
                                        engaged) -> None:
    assert result['outcome'] == 'aborted', result
    assert 'grasp lost (breakaway)' in result['reason'], result
    assert result['aborted_in'] == 'drive_away', result
    assert result['time_to_success_s'] == '' and result['unresolved'] == '', result
    assert any(m.data.startswith('breakaway') for m in events.since(t_start)), \
        'sim_world reported no breakaway'
    assert any(m.data is False for m in attached.since(t_start)), 'attached never went false'
    # Ground truth: the base is at rest and stays there; the clutches are engaged again.
    wait_until(lambda: all(abs(_truth(truth.latest())[n][1]) < 0.02
                           for n in ('base_x', 'base_y')), 5.0, 'base at rest (ground truth)')
    before = _truth(truth.latest())
    truth.wait_for(lambda m: True, 5.0, 'later ground truth', after=time.monotonic() + 0.5)
    after = _truth(truth.latest())
    moved = math.hypot(after['base_x'][0] - before['base_x'][0],
                       after['base_y'][0] - before['base_y'][0])
    assert moved < 0.01, f'base still moving: {moved:.3f} m in 0.5 s after the result'
    engaged.wait_for(lambda m: True, 5.0, '/arm/clutch/engaged')
    assert engaged.latest().data is True, 'clutches not re-engaged at the end'


def test_weak_magnet_full_trial_aborts_with_the_breakaway(procs, probe, tmp_path):
    attached = probe.subscribe('/arm/gripper/attached', Bool, qos=latched_qos())
    events = probe.subscribe('/sim/events', String)
    stack = FullStack(procs, probe, tmp_path, door_opener={'object_profile': 'human'}).start()
    stack.start_trial()
    weaken_at_drive_away(probe, stack.phases, stack.trial_started)
    result = stack.wait_result(timeout_s=60)
    assert_breakaway_abort_and_safe_end(result, t_start=stack.trial_started, truth=stack.truth,
                                        events=events, attached=attached, engaged=stack.engaged)
    assert stack.truth_max(stack.object_joint) < stack.target


def test_weak_magnet_from_the_grasp_pose_aborts_and_the_door_stays_short(procs, probe,
                                                                         tmp_path):
    objects, robot = load_objects(CONFIG / 'doors.yaml'), load_robot(CONFIG / 'robot.yaml')
    auto = plan_trial(objects['human'], robot, Pose2D(0.0, 0.0, 0.0), None, None,
                      speed_mps=1.0, accel_mps2=1.0)
    assert auto.predicted_success        # without the fault this trial opens the door
    door = auto.grasp_pose.inverse()     # door pose in odom: the grasp pose is the spawn pose
    doc = yaml.safe_load((CONFIG / 'sim.yaml').read_text())
    doc['sim_world']['ros__parameters'].update(
        device_dir=str(tmp_path), object='human', start_mode='grasp',
        start_theta3_rad=auto.theta3_0_rad, start_gamma_rad=auto.gamma_rad,
        homed_at_start=True)             # homing would pull the magnet off the plate
    doc['arm_driver']['ros__parameters'].update(can_channel=f'{tmp_path}/can0',
                                                firmata_port=f'{tmp_path}/firmata')
    # The paper's drive-away: 1 m/s at 1 m/s^2 (door_opener defaults), which the bridge allows.
    doc['base_bridge']['ros__parameters'].update(port=f'{tmp_path}/rflex', max_speed_mps=1.0,
                                                 max_accel_mps2=1.0)
    doc['door_opener']['ros__parameters'].update(
        object_profile='human', theta3_0=repr(auto.theta3_0_rad), gamma=repr(auto.gamma_rad),
        door_x_m=door.x_m, door_y_m=door.y_m, door_yaw_rad=door.yaw_rad,
        doors_file=str(CONFIG / 'doors.yaml'), robot_file=str(CONFIG / 'robot.yaml'))
    params = tmp_path / 'sim.yaml'
    params.write_text(yaml.safe_dump(doc))

    procs.start('atrv_sim', 'sim_world', params_file=params)
    wait_until(lambda: all((tmp_path / n).exists() for n in ('rflex', 'can0', 'firmata')), 30,
               'sim_world device links')
    for pkg, exe in (('clutch_arm_driver', 'arm_driver'), ('atrv_base_bridge', 'base_bridge'),
                     ('door_opening_behavior', 'door_opener')):
        procs.start(pkg, exe, params_file=params)
    attached = probe.subscribe('/arm/gripper/attached', Bool, qos=latched_qos())
    engaged = probe.subscribe('/arm/clutch/engaged', Bool, qos=latched_qos())
    events = probe.subscribe('/sim/events', String)
    truth = probe.subscribe('/sim/ground_truth', JointState)
    results = probe.subscribe('/door_opening/result', DiagnosticStatus, latched_qos())
    phases = probe.subscribe('/door_opening/phase', String, latched_qos())

    t_start = time.monotonic()
    replies = []

    def accepted():
        replies.append(probe.call('/door_opening/start', Trigger, timeout_s=10))
        return replies[-1].success or 'not ready' not in replies[-1].message
    wait_until(accepted, 60.0, 'door_opener ready to start', poll_s=0.5)
    assert replies[-1].success, replies[-1].message
    weaken_at_drive_away(probe, phases, t_start)
    result = status_values(results.wait_for(lambda m: True, 60.0, 'trial result',
                                            after=t_start))
    assert_breakaway_abort_and_safe_end(result, t_start=t_start, truth=truth, events=events,
                                        attached=attached, engaged=engaged)
    # The door really did not reach the success angle: aborting was right, not just cautious.
    hinge = max(m.position[list(m.name).index('door_hinge')] for m in truth.since(t_start))
    assert hinge < auto.success_target, f'door at {math.degrees(hinge):.1f} deg'
