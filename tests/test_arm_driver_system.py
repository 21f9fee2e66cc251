"""arm_driver against arm_emulator: two real processes, real DDS, SLCAN and Firmata on ptys.

One driver + emulator pair serves the whole module (start-up costs seconds on a shared machine);
every test leaves the arm engaged, healthy and near zero for the next one, and the destructive
silent-module test runs last. Everything is observed through ROS: /joint_states,
/diagnostics, /arm/clutch/engaged, the services, and the emulator's /sim/ground_truth.
"""

from __future__ import annotations

import math
import os
import signal
import time

import pytest
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.srv import GetState
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from atrv_sim.pty_device import PtyDevice
from door_opening_behavior.conversions import status_values
from rosharness import (
    CONFIG,
    INSTALL,
    REPO_ROOT,
    ProcessGroup,
    RosProbe,
    allocate_domain,
    latched_qos,
    start_emulated_arm,
    wait_status,
    wait_until,
)

pytestmark = pytest.mark.system

JOINTS = ['base_yaw_joint', 'wrist_yaw_joint', 'wrist_pitch_joint']
TOL_RAD = math.radians(0.5)


class ArmRig:
    def __init__(self, procs: ProcessGroup, probe: RosProbe, device_dir) -> None:
        self.procs, self.probe = procs, probe
        self.emulator, self.driver = start_emulated_arm(procs, device_dir, CONFIG / 'sim.yaml')
        self.joint_states = probe.subscribe('/joint_states', JointState, keep=2000)
        self.truth = probe.subscribe('/sim/ground_truth', JointState, keep=500)
        self.diag = probe.subscribe('/diagnostics', DiagnosticArray, keep=500)
        self.engaged = probe.subscribe('/arm/clutch/engaged', Bool, qos=latched_qos())
        self.attached = probe.subscribe('/arm/gripper/attached', Bool, qos=latched_qos())
        self.command_pub = probe.publisher('/arm/command', JointTrajectory)
        self.push_pub = probe.publisher('/sim/push_joint', JointState)
        self.e_stop_pub = probe.publisher('/e_stop', Bool, qos=latched_qos())

    # -- helpers -------------------------------------------------------------------------------
    def status(self, name: str, predicate=lambda s: True, timeout_s: float = 5.0,
               after: float = -math.inf):
        return wait_status(self.diag, name, predicate, timeout_s, after)

    values = staticmethod(status_values)

    def truth_now(self) -> dict[str, float]:
        msg = self.truth.wait_for(lambda m: True, 5.0, 'ground truth', after=time.monotonic())
        return dict(zip(msg.name, msg.position))

    def wait_truth(self, targets: dict[str, float], timeout_s: float = 10.0):
        def near(msg):
            pos = dict(zip(msg.name, msg.position))
            return all(abs(pos[j] - t) <= TOL_RAD for j, t in targets.items())
        return self.truth.wait_for(near, timeout_s, f'ground truth at {targets}',
                                   after=time.monotonic())

    def command(self, targets: dict[str, float], duration_s: float = 0.0) -> None:
        msg = JointTrajectory()
        msg.joint_names = list(targets)
        point = JointTrajectoryPoint(positions=[float(v) for v in targets.values()])
        point.time_from_start = Duration(sec=int(duration_s),
                                         nanosec=int((duration_s % 1) * 1e9))
        msg.points = [point]
        self.command_pub.publish(msg)

    def set_engaged(self, engaged: bool):
        return self.probe.call('/arm/clutch/set_engaged', SetBool,
                               SetBool.Request(data=engaged), timeout_s=10)

    def set_attached(self, attached: bool):
        return self.probe.call('/arm/gripper/set_attached', SetBool,
                               SetBool.Request(data=attached), timeout_s=10)

    def trigger(self, name: str):
        return self.probe.call(name, Trigger, timeout_s=20)

    def push(self, joint: str, angle_rad: float) -> None:
        self.push_pub.publish(JointState(name=[joint], position=[angle_rad]))

    def wait_active(self) -> None:
        self.status('arm_driver: controller', lambda s: s.message == 'active', timeout_s=40)


@pytest.fixture(scope='module')
def rig(request, tmp_path_factory):
    lease = allocate_domain()
    log_dir = tmp_path_factory.mktemp('arm_rig')
    procs = ProcessGroup(lease.domain_id, log_dir, install=INSTALL, cwd=REPO_ROOT)
    probe = RosProbe(lease.domain_id)
    failed_before = request.session.testsfailed
    try:
        rig = ArmRig(procs, probe, log_dir)
        rig.wait_active()
        yield rig
    finally:
        if request.session.testsfailed > failed_before:
            print(procs.logs())
        probe.close()
        procs.stop_all()
        lease.release()


def test_startup_homes_and_publishes_joint_states_at_100hz(rig):
    reply = rig.probe.call('/arm_driver/get_state', GetState, timeout_s=10)
    assert reply.current_state.label == 'active'
    for j in JOINTS:  # the emulator powers up off zero; homing drives every module to 0
        module = rig.status(f'arm_driver: {j} module', after=time.monotonic())
        assert 'HOME_OK' in rig.values(module)['state_flags'], rig.values(module)
    rig.wait_truth({j: 0.0 for j in JOINTS}, timeout_s=5)
    # the board reset when the driver opened its port: set up only after its firmware report
    io = rig.values(rig.status('arm_driver: I/O bridge', lambda s: s.message == 'ready'))
    assert float(io['boot_wait_s']) >= 0.25 and io['unheard_input_pins'] == 'none', io
    module = rig.values(rig.status('arm_driver: wrist_yaw_joint module'))
    assert (module['firmware_version'], module['config_flags'], module['poll']) == (
        '0x3518', 'none', 'pos_state_dio')

    start = time.monotonic()
    wait_until(lambda: len(rig.joint_states.since(start)) >= 200, 10, '200 joint states')
    stamps = [ts for ts, _ in rig.joint_states.stamped_since(start)]
    rate_hz = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    assert rate_hz >= 100.0, f'/joint_states at {rate_hz:.1f} Hz'
    msg = rig.joint_states.latest()
    assert list(msg.name) == JOINTS
    assert all(abs(p) < TOL_RAD for p in msg.position)
    assert rig.engaged.wait_for(lambda m: m.data, 5, 'engaged true')


def test_trajectory_moves_each_joint_within_half_a_degree(rig):
    targets = {'base_yaw_joint': 0.4, 'wrist_yaw_joint': -0.35, 'wrist_pitch_joint': 0.25}
    rig.command(targets, duration_s=1.0)
    rig.wait_truth(targets, timeout_s=10)
    rig.joint_states.wait_for(
        lambda m: all(abs(p - targets[n]) <= TOL_RAD for n, p in zip(m.name, m.position)),
        5, 'joint_states at target', after=time.monotonic())
    # limits are checked: out of range is refused and nothing moves
    rig.command({'base_yaw_joint': 9.0})
    status = rig.status('arm_driver: controller',
                        lambda s: 'outside' in rig.values(s)['last_refusal'])
    assert 'base_yaw_joint' in rig.values(status)['last_refusal']
    rig.command({j: 0.0 for j in JOINTS})
    rig.wait_truth({j: 0.0 for j in JOINTS}, timeout_s=10)


def test_multi_point_trajectory_passes_through_its_middle_point(rig):
    """The arm goes out to the middle point and comes back to the last one, in that order,
    rather than straight to the last point (where it already is)."""
    rig.wait_truth({j: 0.0 for j in JOINTS}, timeout_s=10)
    msg = JointTrajectory(joint_names=['base_yaw_joint'])
    for t, angle in ((1.0, 0.35), (2.5, 0.0)):
        msg.points.append(JointTrajectoryPoint(
            positions=[angle], time_from_start=Duration(sec=int(t), nanosec=int(t % 1 * 1e9))))
    sent = time.monotonic()
    rig.command_pub.publish(msg)
    t_out, _ = rig.truth.wait_for_stamped(
        lambda m: abs(dict(zip(m.name, m.position))['base_yaw_joint'] - 0.35) <= TOL_RAD,
        5.0, 'base_yaw at the middle point', after=sent)
    t_back, _ = rig.truth.wait_for_stamped(
        lambda m: abs(dict(zip(m.name, m.position))['base_yaw_joint']) <= TOL_RAD,
        6.0, 'base_yaw back at the last point', after=t_out)
    assert t_back - sent >= 2.0, f'back after {t_back - sent:.2f} s: too early for 2.5 s'
    status = rig.status('arm_driver: controller',
                        lambda s: rig.values(s).get('trajectory_points_pending') == '0',
                        after=t_back)
    assert rig.values(status)['trajectories_cut'] == '0'


def test_disengage_refuses_motion_and_reengage_waits_for_the_spring(rig):
    reply = rig.set_engaged(False)
    assert reply.success, reply.message
    rig.engaged.wait_for(lambda m: not m.data, 5, 'engaged false', after=-math.inf)
    io = rig.status('arm_driver: I/O bridge', lambda s: rig.values(s)[
        'base_yaw_joint_pin_locked'] == 'False' and rig.values(s)[
        'wrist_yaw_joint_pin_locked'] == 'False', timeout_s=5)
    assert rig.values(io)['base_yaw_joint_solenoid'] == 'True'
    msg = rig.joint_states.wait_for(lambda m: True, 2, 'joint states', after=time.monotonic())
    pos = dict(zip(msg.name, msg.position))
    assert math.isnan(pos['base_yaw_joint']) and math.isnan(pos['wrist_yaw_joint'])
    assert math.isfinite(pos['wrist_pitch_joint'])

    before = rig.truth_now()
    rig.command({'wrist_yaw_joint': 0.5})
    rig.status('arm_driver: controller',
               lambda s: 'wrist_yaw_joint: clutch is compliant' in rig.values(s)['last_refusal'])
    time.sleep(0.5)  # observation window: a wrongly accepted move would show by now
    assert abs(rig.truth_now()['wrist_yaw_joint'] - before['wrist_yaw_joint']) < TOL_RAD

    # the door holds the joint away from its lock angle: re-engaging fails with a reason
    rig.push('wrist_yaw_joint', 0.35)
    wait_until(lambda: abs(rig.truth_now()['wrist_yaw_joint'] - 0.35) < 0.01, 5, 'joint held')
    reply = rig.set_engaged(True)
    assert not reply.success
    assert 'wrist_yaw_joint' in reply.message and 'did not lock' in reply.message, reply.message
    # released: the spring returns it and the pins drop in
    rig.push('wrist_yaw_joint', math.nan)
    reply = rig.set_engaged(True)
    assert reply.success, reply.message
    rig.engaged.wait_for(lambda m: m.data, 5, 'engaged true', after=-math.inf)
    assert abs(rig.truth_now()['wrist_yaw_joint']) < math.radians(1.0)
    msg = rig.joint_states.wait_for(lambda m: True, 2, 'joint states', after=time.monotonic())
    assert all(math.isfinite(p) for p in msg.position)


def test_stuck_pin_fails_reengage_and_motion_stays_refused(rig):
    assert rig.set_engaged(False).success
    assert rig.probe.call('/sim/fault/stuck_pin', SetBool, SetBool.Request(data=True)).success
    try:
        reply = rig.set_engaged(True)
        assert not reply.success
        assert 'did not lock' in reply.message, reply.message
        rig.command({'base_yaw_joint': 0.3})
        rig.status('arm_driver: controller',
                   lambda s: 'base_yaw_joint: clutch is compliant' in rig.values(s)[
                       'last_refusal'])
        time.sleep(0.3)  # observation window: a wrongly accepted move would show by now
        assert abs(rig.truth_now()['base_yaw_joint']) < TOL_RAD
    finally:
        rig.probe.call('/sim/fault/stuck_pin', SetBool, SetBool.Request(data=False))
    reply = rig.set_engaged(True)
    assert reply.success, reply.message


def test_garbage_on_can_and_serial_is_counted_and_e_stop_latches(rig):
    def counts():
        can = rig.values(rig.status('arm_driver: CAN bus', after=time.monotonic()))
        io = rig.values(rig.status('arm_driver: I/O bridge', after=time.monotonic()))
        return (int(can['garbage_lines']) + int(can['malformed_frames'])
                + int(can['foreign_frames']), int(io['discarded_bytes']))
    can0, io0 = counts()
    for _ in range(3):
        assert rig.trigger('/sim/fault/can_garbage').success
        assert rig.trigger('/sim/fault/firmata_garbage').success
    wait_until(lambda: (lambda c: c[0] > can0 and c[1] > io0)(counts()), 10, 'garbage counted')
    assert rig.driver.alive()
    rig.command({'wrist_pitch_joint': 0.2})  # still fully working
    rig.wait_truth({'wrist_pitch_joint': 0.2}, timeout_s=8)

    t = time.monotonic()
    rig.e_stop_pub.publish(Bool(data=True))
    rig.status('arm_driver: controller', lambda s: s.message == 'e-stop latched', after=t)
    rig.command({'wrist_pitch_joint': 0.0})
    rig.status('arm_driver: controller',
               lambda s: 'e-stop' in rig.values(s)['last_refusal'])
    time.sleep(0.3)  # observation window: a move through the e-stop would show by now
    assert abs(rig.truth_now()['wrist_pitch_joint'] - 0.2) < TOL_RAD
    t = time.monotonic()
    rig.e_stop_pub.publish(Bool(data=False))
    rig.status('arm_driver: controller', lambda s: s.message == 'active', after=t)
    rig.command({'wrist_pitch_joint': 0.0})
    rig.wait_truth({'wrist_pitch_joint': 0.0}, timeout_s=8)


def test_e_stop_holds_magnet_and_pins_and_one_recover_reengages_after_release(rig):
    t = time.monotonic()
    assert rig.set_attached(True).success
    rig.attached.wait_for(lambda m: m.data, 5, 'attached true', after=t)
    t = time.monotonic()
    assert rig.set_engaged(False).success
    rig.engaged.wait_for(lambda m: not m.data, 5, 'engaged false', after=t)
    t = time.monotonic()
    rig.e_stop_pub.publish(Bool(data=True))
    try:
        latched = rig.status('arm_driver: controller', lambda s: s.message == 'e-stop latched',
                             after=t)
        refused_before = int(rig.values(latched)['e_stop_refusals'])
        t = time.monotonic()
        for reply in (rig.set_attached(False), rig.set_engaged(False), rig.set_engaged(True)):
            assert not reply.success and 'e-stop is latched' in reply.message, reply.message
        rig.status('arm_driver: controller', lambda s: int(
            rig.values(s)['e_stop_refusals']) == refused_before + 3, after=t)
        io = rig.values(rig.status('arm_driver: I/O bridge', after=time.monotonic()))
        assert io['magnet'] == 'True' and io['base_yaw_joint_solenoid'] == 'True', io
        assert io['base_yaw_joint_pin_locked'] == 'False', io
        assert rig.attached.wait_for(lambda m: True, 3, 'attached', after=time.monotonic()).data
        assert not rig.engaged.latest().data
        reply = rig.trigger('/arm/recover')
        assert not reply.success and 'release /e_stop' in reply.message, reply.message
    finally:
        t = time.monotonic()
        rig.e_stop_pub.publish(Bool(data=False))
    rig.status('arm_driver: controller', lambda s: s.message == 'active', after=t)
    t = time.monotonic()
    reply = rig.trigger('/arm/recover')
    assert reply.success, reply.message
    assert 'magnet still on' in reply.message, reply.message
    rig.engaged.wait_for(lambda m: m.data, 5, 'engaged true', after=t)
    # recover does not let go of the grasp; releasing it stays the caller's decision
    assert rig.attached.wait_for(lambda m: True, 3, 'attached', after=time.monotonic()).data
    t = time.monotonic()
    assert rig.set_attached(False).success
    rig.attached.wait_for(lambda m: not m.data, 5, 'attached false', after=t)


def test_silent_module_is_error_within_half_a_second_and_halts_the_others(rig):
    reply = rig.probe.call('/sim/fault/silent_module', SetBool, SetBool.Request(data=True))
    t0 = time.monotonic()
    assert reply.success
    status = rig.status('arm_driver: wrist_yaw_joint module', lambda s: s.level == bytes([2]),
                        timeout_s=3, after=t0)
    arrival = next(ts for ts, m in rig.diag.stamped_since(t0) if any(
        s.name == status.name and s.level == bytes([2]) for s in m.status))
    assert arrival - t0 <= 0.5, f'ERROR reported after {arrival - t0:.2f} s'
    assert 'not responding' in status.message
    for j in ('base_yaw_joint', 'wrist_pitch_joint'):
        other = rig.status(f'arm_driver: {j} module',
                           lambda s: 'HALTED' in rig.values(s).get('state_flags', ''),
                           timeout_s=3)
        assert other.level != bytes([0])
    rig.command({'wrist_pitch_joint': 0.3})
    rig.status('arm_driver: controller', lambda s: 'fault latched' in rig.values(s)[
        'last_refusal'])
    assert not rig.trigger('/arm/recover').success  # still silent
    rig.probe.call('/sim/fault/silent_module', SetBool, SetBool.Request(data=False))
    reply = rig.trigger('/arm/recover')
    assert reply.success, reply.message
    rig.command({'wrist_pitch_joint': 0.3})
    rig.wait_truth({'wrist_pitch_joint': 0.3}, timeout_s=8)


def test_unplugged_can_adapter_faults_the_arm_and_recover_works_once_it_is_back(rig):
    t0 = time.monotonic()
    assert rig.probe.call('/sim/fault/can_port', SetBool, SetBool.Request(data=False)).success
    try:
        bus = rig.status('arm_driver: CAN bus',
                         lambda s: s.message == 'interface lost, reopening', timeout_s=5, after=t0)
        assert bus.level == bytes([2]) and int(rig.values(bus)['link_losses']) >= 1
        rig.status('arm_driver: wrist_pitch_joint module',
                   lambda s: 'not responding' in s.message, timeout_s=5, after=t0)
        assert rig.driver.alive()
        rig.command({'wrist_pitch_joint': 0.3})
        rig.status('arm_driver: controller',
                   lambda s: 'fault latched' in rig.values(s)['last_refusal'], after=t0)
        assert not rig.trigger('/arm/recover').success     # no adapter, no modules
    finally:
        t1 = time.monotonic()
        assert rig.probe.call('/sim/fault/can_port', SetBool, SetBool.Request(data=True)).success
    bus = rig.status('arm_driver: CAN bus', lambda s: s.message == 'open', timeout_s=10, after=t1)
    assert bus.level == bytes([0]) and int(rig.values(bus)['reconnects']) >= 1
    reply = rig.trigger('/arm/recover')
    assert reply.success, reply.message
    rig.command({'wrist_pitch_joint': 0.3})
    rig.wait_truth({'wrist_pitch_joint': 0.3}, timeout_s=8)
    rig.command({'wrist_pitch_joint': 0.0})
    rig.wait_truth({'wrist_pitch_joint': 0.0}, timeout_s=8)


def test_a_board_that_resets_by_itself_is_set_up_again(rig):
    t0 = time.monotonic()
    assert rig.trigger('/sim/fault/firmata_reset').success
    io = rig.status('arm_driver: I/O bridge', lambda s: rig.values(s)['board_resets'] == '1'
                    and s.message == 'ready', timeout_s=5, after=t0)
    assert int(rig.values(io)['setup_attempts']) >= 2
    assert rig.engaged.wait_for(lambda m: m.data, 5, 'engaged again')


def test_sigterm_puts_the_firmata_outputs_into_their_safe_state(rig):
    """The rig's last test: it ends the driver."""
    assert rig.set_attached(False).success
    reply = rig.set_engaged(False)          # solenoids energised, pins out
    assert reply.success, reply.message
    os.kill(rig.driver.pid, signal.SIGTERM)
    wait_until(lambda: not rig.driver.alive(), 10, 'arm_driver ended by SIGTERM')
    assert 'safe state: clutch solenoids off (pins spring in), magnet off' in rig.driver.log()


def test_a_port_with_no_board_fails_configure_naming_the_board(procs, probe, tmp_path):
    devices = [PtyDevice(tmp_path / 'can0'), PtyDevice(tmp_path / 'firmata')]   # silent ptys
    try:
        driver = procs.start('clutch_arm_driver', 'arm_driver', params_file=CONFIG / 'sim.yaml',
                             ros_args=['-p', f'can_channel:={tmp_path}/can0',
                                       '-p', f'firmata_port:={tmp_path}/firmata',
                                       '-p', 'firmata_boot_timeout_s:=0.5'])
        wait_until(lambda: 'configure failed' in driver.log(), 20, 'configure failure logged')
        assert (f'Firmata board on {tmp_path}/firmata: set-up failed: no firmware report within '
                '0.5 s') in driver.log()
        assert driver.alive()
    finally:
        for dev in devices:
            dev.close()


def test_missing_devices_fail_configure_with_a_reason(procs, probe, tmp_path):
    """No emulator: configure fails cleanly, the node stays up and unconfigured."""
    driver = procs.start('clutch_arm_driver', 'arm_driver', params_file=CONFIG / 'sim.yaml',
                         ros_args=['-p', f'can_channel:={tmp_path}/can0',
                                   '-p', f'firmata_port:={tmp_path}/firmata'])
    wait_until(lambda: 'configure failed' in driver.log(), 20, 'configure failure logged')
    assert 'can0' in driver.log()
    reply = probe.call('/arm_driver/get_state', GetState, timeout_s=10)
    assert reply.current_state.label == 'unconfigured'
    assert driver.alive()
