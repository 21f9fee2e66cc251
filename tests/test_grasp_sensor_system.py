"""The grasp-contact sensor end to end at driver level: real arm_driver + arm_emulator processes.

The emulator's Firmata board reports the kinematic plant's `grasp_attached()` on D4 and offers
/sim/fault/weak_magnet (the magnet holds nothing). Everything is observed through ROS:
/arm/gripper/attached, /arm/gripper/set_attached, /diagnostics and /sim/events.
"""

from __future__ import annotations

import math
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Bool, String
from std_srvs.srv import SetBool

from door_opening_behavior.conversions import status_values
from rosharness import CONFIG, latched_qos, start_emulated_arm, wait_status, wait_until

pytestmark = pytest.mark.system


class Rig:
    def __init__(self, procs, probe, device_dir, driver_args=()) -> None:
        self.probe = probe
        _, self.driver = start_emulated_arm(procs, device_dir, CONFIG / 'sim.yaml',
                                            driver_args=driver_args)
        self.attached = probe.subscribe('/arm/gripper/attached', Bool, qos=latched_qos())
        self.engaged = probe.subscribe('/arm/clutch/engaged', Bool, qos=latched_qos())
        self.diag = probe.subscribe('/diagnostics', DiagnosticArray, keep=500)
        self.events = probe.subscribe('/sim/events', String)

    def status(self, name: str, predicate=lambda s: True, timeout_s: float = 5.0,
               after: float = -math.inf):
        return wait_status(self.diag, name, predicate, timeout_s, after)

    values = staticmethod(status_values)

    def wait_active(self) -> None:
        self.status('arm_driver: controller', lambda s: s.message == 'active', timeout_s=40)

    def call(self, name, data: bool):
        return self.probe.call(name, SetBool, SetBool.Request(data=data), timeout_s=10)


def test_attached_follows_the_magnet_and_a_weak_magnet_breakaway(procs, probe, tmp_path):
    rig = Rig(procs, probe, tmp_path)
    rig.wait_active()
    rig.attached.wait_for(lambda m: m.data is False, 5, 'attached false (magnet off)')

    reply = rig.call('/arm/gripper/set_attached', True)
    assert reply.success and 'contact confirmed' in reply.message, reply.message
    rig.attached.wait_for(lambda m: m.data, 2, 'attached true')
    rig.status('arm_driver: gripper', lambda s: s.message == 'attached')

    # As in drive_away: clutches open, so /joint_states cannot see the arm any more.
    assert rig.call('/arm/clutch/set_engaged', False).success
    rig.engaged.wait_for(lambda m: not m.data, 5, 'engaged false')

    # Unchanged state is still re-published (a late joiner or a lost sample catches up).
    t = time.monotonic()
    wait_until(lambda: len([m for m in rig.attached.since(t) if m.data]) >= 2, 4,
               'attached re-published while unchanged')

    t_fault = time.monotonic()
    assert rig.call('/sim/fault/weak_magnet', True).success
    lost_at, _ = rig.attached.wait_for_stamped(lambda m: m.data is False, 1.0,
                                               'attached false after the fault', after=t_fault)
    assert lost_at - t_fault < 0.5, f'grasp loss published {lost_at - t_fault:.2f} s late'
    gripper = rig.status('arm_driver: gripper', lambda s: s.level == bytes([1]), after=t_fault)
    assert gripper.message == 'magnet on, no contact'
    assert rig.values(gripper)['grasp_losses'] == '1'
    rig.events.wait_for(lambda m: m.data.startswith('breakaway'), 2, 'breakaway event')

    # While the magnet holds nothing, attaching is refused with a reason.
    reply = rig.call('/arm/gripper/set_attached', True)
    assert not reply.success and 'no contact' in reply.message, reply.message

    # Fault cleared: the magnet (still on) holds again; release and re-engage end clean.
    assert rig.call('/sim/fault/weak_magnet', False).success
    rig.attached.wait_for(lambda m: m.data, 2, 'attached again', after=time.monotonic() - 0.1)
    assert rig.call('/arm/gripper/set_attached', False).success
    rig.attached.wait_for(lambda m: not m.data, 2, 'attached false after release',
                          after=time.monotonic() - 0.1)
    assert rig.call('/arm/clutch/set_engaged', True).success
    gripper = rig.status('arm_driver: gripper', lambda s: s.message == 'magnet off',
                         after=time.monotonic())
    assert rig.values(gripper)['grasp_losses'] == '1'   # a commanded release is no breakaway


def test_without_a_sensor_attach_is_unconfirmed_and_nothing_is_published(procs, probe,
                                                                          tmp_path):
    rig = Rig(procs, probe, tmp_path, driver_args=['-p', 'grasp_sensor_pin:=-1'])
    rig.wait_active()
    reply = rig.call('/arm/gripper/set_attached', True)
    assert reply.success and 'cannot be confirmed' in reply.message, reply.message
    gripper = rig.status('arm_driver: gripper', after=time.monotonic())
    assert rig.values(gripper)['attached'] == 'unknown'
    assert probe.node.count_publishers('/arm/gripper/attached') == 0
    assert rig.attached.latest() is None
    assert rig.call('/arm/gripper/set_attached', False).success


def test_mujoco_breakaway_under_a_weak_magnet_reaches_the_driver(procs, probe, tmp_path):
    """sim_world (MuJoCo) + arm_driver: the magnet on the handle plate at the paper's start
    pose (theta3 0, gamma 0: homing does not move the arm), clutches open, weak magnet, then the
    free wrist joint is pulled: the weld breaks away and /arm/gripper/attached goes false."""
    from sensor_msgs.msg import JointState

    procs.start('atrv_sim', 'sim_world', params_file=CONFIG / 'sim.yaml',
                ros_args=['-p', f'device_dir:={tmp_path}', '-p', 'start_mode:=grasp',
                          '-p', 'start_theta3_rad:=0.0', '-p', 'start_gamma_rad:=0.0'])
    wait_until(lambda: (tmp_path / 'can0').exists() and (tmp_path / 'firmata').exists(), 30,
               'sim_world device links')
    driver = procs.start('clutch_arm_driver', 'arm_driver', params_file=CONFIG / 'sim.yaml',
                         ros_args=['-p', f'can_channel:={tmp_path}/can0',
                                   '-p', f'firmata_port:={tmp_path}/firmata'])
    rig = Rig.__new__(Rig)
    rig.probe, rig.driver = probe, driver
    rig.attached = probe.subscribe('/arm/gripper/attached', Bool, qos=latched_qos())
    rig.engaged = probe.subscribe('/arm/clutch/engaged', Bool, qos=latched_qos())
    rig.diag = probe.subscribe('/diagnostics', DiagnosticArray, keep=500)
    rig.events = probe.subscribe('/sim/events', String)
    rig.wait_active()

    reply = rig.call('/arm/gripper/set_attached', True)
    assert reply.success and 'contact confirmed' in reply.message, reply.message
    rig.events.wait_for(lambda m: m.data.startswith('grasp: attached'), 2, 'MuJoCo grasp')
    assert rig.call('/arm/clutch/set_engaged', False).success
    rig.engaged.wait_for(lambda m: not m.data, 5, 'engaged false')
    t = time.monotonic()
    wait_until(lambda: len(rig.attached.since(t)) >= 2, 4, 'two sensor readings, clutches open')
    assert all(m.data for m in rig.attached.since(t)), 'the grasp holds by itself, clutches open'

    push = probe.publisher('/sim/push_joint', JointState)

    def pull(until_s: float) -> None:
        """Turn the free wrist joint 0.3 rad over 1 s against the grasped door, then hold."""
        t0 = time.monotonic()
        wait_until(lambda: push.publish(JointState(name=['wrist_yaw_joint'], position=[
            0.3 * min(1.0, time.monotonic() - t0)])) or time.monotonic() - t0 > until_s
            or any(not m.data for m in rig.attached.since(t0)), until_s + 1, 'pull', poll_s=0.01)
        push.publish(JointState(name=['wrist_yaw_joint'], position=[math.nan]))

    # Full strength: the same pull does not tear the plate off.
    t_strong = time.monotonic()
    pull(1.5)
    held = rig.attached.since(t_strong)
    assert held and all(m.data for m in held), 'full-strength magnet let go'
    assert not any(m.data.startswith('breakaway') for m in rig.events.since(t_strong))

    assert rig.call('/sim/fault/weak_magnet', True).success
    t_pull = time.monotonic()
    pull(3.0)
    rig.attached.wait_for(lambda m: not m.data, 1, 'attached false after the pull', after=t_pull)
    rig.events.wait_for(lambda m: m.data.startswith('breakaway'), 2, 'breakaway event')
    # the report and its loss counter come from one sample; one loss, counted once
    gripper = rig.status('arm_driver: gripper', lambda s: s.level == bytes([1]), after=t_pull)
    assert rig.values(gripper)['grasp_losses'] == '1', rig.values(gripper)

    # Clean end: magnet off, the spring returns the joint, the pins drop in.
    assert rig.call('/arm/gripper/set_attached', False).success
    wait_until(lambda: rig.call('/arm/clutch/set_engaged', True).success, 10, 're-engaged',
               poll_s=0.5)
    rig.engaged.wait_for(lambda m: m.data, 5, 'engaged true', after=t_pull)
