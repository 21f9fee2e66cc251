"""sim_world as the drivers see it: real sim_world and base_bridge processes, ROS only.

The base bridge drives the MuJoCo base through the rFLEX emulator on a pty (the real wire
protocol); ground truth, events, faults and reset are checked through ROS."""

from __future__ import annotations

import math

import pytest
from geometry_msgs.msg import Twist
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from rosharness import CONFIG, latched_qos, wait_until

pytestmark = pytest.mark.system

NAMES = {'base_x', 'base_y', 'base_yaw', 'base_yaw_joint', 'wrist_yaw_joint',
         'wrist_pitch_joint', 'door_hinge'}


def truth(msg: JointState) -> dict[str, float]:
    return dict(zip(msg.name, msg.position))


def test_bridge_drives_the_mujoco_base_and_faults_and_reset_work(procs, probe, tmp_path):
    procs.start('atrv_sim', 'sim_world', params_file=CONFIG / 'sim.yaml',
                ros_args=['-p', f'device_dir:={tmp_path}', '-p', 'start_mode:=pose',
                          '-p', 'start_x_m:=0.4', '-p', 'start_y_m:=2.0',
                          '-p', 'start_yaw_rad:=1.5708'])
    gt = probe.subscribe('/sim/ground_truth', JointState)
    events = probe.subscribe('/sim/events', String)
    first = gt.wait_for(lambda m: NAMES <= set(m.name), 20.0, 'ground truth with all names')
    start = truth(first)
    assert start['base_y'] == pytest.approx(2.0, abs=0.01)
    assert start['door_hinge'] == pytest.approx(0.0, abs=1e-3)

    procs.start('atrv_base_bridge', 'base_bridge', params_file=CONFIG / 'sim.yaml',
                ros_args=['-p', f'port:={tmp_path}/rflex'])
    cmd = probe.publisher('/cmd_vel', Twist)
    twist = Twist()
    twist.linear.x = 0.3

    def moved(msg):
        cmd.publish(twist)   # keep the bridge's command timeout fed while we wait
        return truth(msg).get('base_y', 0.0) > start['base_y'] + 0.15

    gt.wait_for(moved, 25.0, 'the base driven forward (+Y) through rFLEX')
    moved_to = truth(gt.latest())
    assert abs(moved_to['base_x'] - start['base_x']) < 0.05   # straight: no lateral slip

    reply = probe.call('/sim/fault/rflex_garbage', Trigger, timeout_s=10)
    assert reply.success
    events.wait_for(lambda m: m.data.startswith('fault: garbage rflex'), 10.0, 'fault event')
    # the rFLEX's joystick held: the bridge reports it (and stops obeying autonomy)
    source = probe.subscribe('/base/active_source', String, latched_qos())
    reply = probe.call('/sim/fault/rflex_joystick', SetBool, SetBool.Request(data=True))
    assert reply.success
    events.wait_for(lambda m: m.data == 'fault: rflex joystick held', 10.0, 'joystick event')
    source.wait_for(lambda m: m.data == 'joystick', 5.0, 'the bridge sees the joystick')
    assert probe.call('/sim/fault/rflex_joystick', SetBool, SetBool.Request(data=False)).success
    # the USB-CAN adapter unplugged (its device node goes) and a fresh one plugged in
    assert probe.call('/sim/fault/can_port', SetBool, SetBool.Request(data=False)).success
    events.wait_for(lambda m: m.data == 'fault: can adapter unplugged', 10.0, 'unplug event')
    assert not (tmp_path / 'can0').exists()
    assert probe.call('/sim/fault/can_port', SetBool, SetBool.Request(data=True)).success
    events.wait_for(lambda m: m.data == 'fault: can adapter plugged in', 10.0, 'plug-in event')
    assert (tmp_path / 'can0').exists()
    reply = probe.call('/sim/fault/weak_magnet', SetBool, SetBool.Request(data=True))
    assert reply.success
    reply = probe.call('/sim/fault/stuck_pin', SetBool, SetBool.Request(data=True))
    assert reply.success

    assert probe.call('/sim/reset', Trigger, timeout_s=10).success
    events.wait_for(lambda m: m.data.startswith('reset:'), 10.0, 'reset event')
    gt.wait_for(lambda m: abs(truth(m).get('base_y', 0.0) - 2.0) < 0.02, 10.0,
                'base back at its start pose')


def test_grasp_start_pose_and_push_joint(procs, probe, tmp_path):
    procs.start('atrv_sim', 'sim_world', params_file=CONFIG / 'sim.yaml',
                ros_args=['-p', f'device_dir:={tmp_path}', '-p', 'start_theta3_rad:=0.5236',
                          '-p', 'start_gamma_rad:=0.5236', '-p', 'object:=cabinet'])
    gt = probe.subscribe('/sim/ground_truth', JointState)
    msg = gt.wait_for(lambda m: NAMES <= set(m.name), 20.0, 'ground truth')
    state = truth(msg)
    # theta4 = gamma - theta3 = 0, theta3 = 30 deg: the arm sits at the paper's grasp angles
    assert state['wrist_yaw_joint'] == pytest.approx(math.radians(30), abs=0.01)
    assert state['base_yaw_joint'] == pytest.approx(0.0, abs=0.01)
    # pins are in: pushing an engaged joint does nothing
    push = probe.publisher('/sim/push_joint', JointState)
    wait_until(lambda: push.get_subscription_count() >= 1, 10.0, 'sim_world on /sim/push_joint')
    push.publish(JointState(name=['wrist_yaw_joint'], position=[1.0]))
    later = gt.wait_for(lambda m: m.header.stamp.sec > msg.header.stamp.sec + 1, 10.0, 'later')
    assert truth(later)['wrist_yaw_joint'] == pytest.approx(math.radians(30), abs=0.01)
