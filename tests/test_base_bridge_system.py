"""base_bridge + rflex_emulator as real processes, checked through ROS only.

One bridge/emulator pair serves the whole module (the tests leave the base stopped for the
next one); ground truth is the emulator's kinematic base on /sim/ground_truth, and what reached
the "hardware" is the emulator's /sim/rflex/setpoint.
"""

from __future__ import annotations

import math
import threading
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String
from std_srvs.srv import SetBool, Trigger

from rosharness import (
    CONFIG,
    INSTALL,
    REPO_ROOT,
    ProcessGroup,
    RosProbe,
    allocate_domain,
    latched_qos,
    wait_until,
)

pytestmark = pytest.mark.system

CMD_TIMEOUT_S = 0.25
RESEND_PERIOD_S = 0.05
HOLD_S = 1.0


def twist(v: float, w: float) -> Twist:
    msg = Twist()
    msg.linear.x, msg.angular.z = float(v), float(w)
    return msg


def yaw_of(odom: Odometry) -> float:
    q = odom.pose.pose.orientation
    return 2.0 * math.atan2(q.z, q.w)


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def bridge_status(msg: DiagnosticArray, name: str = 'base_bridge: rflex'):
    for st in msg.status:
        if st.name == name:
            return st.level[0], st.message, {kv.key: kv.value for kv in st.values}
    return None


def emulator_brake_on(msg: DiagnosticArray) -> bool | None:
    st = bridge_status(msg, 'rflex_emulator')
    return None if st is None else st[2]['brake_on'] == 'True'


class Repeater:
    """Publishes one Twist at a fixed rate on a thread (a joystick / planner stand-in)."""

    def __init__(self, pub, v: float, w: float, rate_hz: float = 20.0) -> None:
        self.pub, self.msg, self.period = pub, twist(v, w), 1.0 / rate_hz
        self.first_s = self.last_s = None
        self.last_wall_s = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.pub.publish(self.msg)
            self.last_s, self.last_wall_s = time.monotonic(), time.time()
            self.first_s = self.first_s or self.last_s
            self._stop.wait(self.period)

    def stop(self) -> float:
        """Stop publishing; returns the wall time of the last message."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        return self.last_wall_s


class Rig:
    def __init__(self, probe: RosProbe, group: ProcessGroup) -> None:
        self.probe, self.group = probe, group
        self.odom = probe.subscribe('/odom', Odometry)
        self.truth = probe.subscribe('/sim/ground_truth', JointState)
        self.setpoint = probe.subscribe('/sim/rflex/setpoint', JointState)
        self.source = probe.subscribe('/base/active_source', String, latched_qos())
        self.bumper = probe.subscribe('/base/bumper', Bool, latched_qos())
        self.diag = probe.subscribe('/diagnostics', DiagnosticArray, keep=200)
        self.cmd = probe.publisher('/cmd_vel', Twist)
        self.teleop = probe.publisher('/teleop/cmd_vel', Twist)
        self.e_stop = probe.publisher('/e_stop', Bool, latched_qos())

    def truth_pose(self) -> tuple[float, float, float]:
        """Ground truth sampled after this call: `latest()` may predate the last motion when
        the emulator's 20 Hz publisher or this probe lags on a loaded machine."""
        m = self.truth.wait_for(lambda m: True, 3.0, 'a fresh ground-truth sample',
                                after=time.monotonic())
        return tuple(m.position)

    def wait_still(self, timeout_s: float = 5.0) -> Odometry:
        """Until the base has stopped: odometry velocity zero after at least one fresh report."""
        after = time.monotonic()
        return self.odom.wait_for(
            lambda m: abs(m.twist.twist.linear.x) < 1e-4 and abs(m.twist.twist.angular.z) < 1e-4,
            timeout_s, 'the base at rest', after=after)

    def wait_source(self, name: str, timeout_s: float, after: float = -math.inf) -> float:
        """Arrival time (monotonic) of the first /base/active_source == name after `after`."""
        return self.source.wait_for_stamped(lambda m: m.data == name, timeout_s,
                                            f'active source {name}', after=after)[0]

    def drive(self, v: float, w: float, duration_s: float) -> float:
        rep = Repeater(self.cmd, v, w)
        time.sleep(duration_s)  # the commanded duration itself, not a synchronisation
        return rep.stop()

    def alive(self) -> bool:
        return all(p.alive() for p in self.group.procs)


@pytest.fixture(scope='module')
def rig(request, tmp_path_factory):
    lease = allocate_domain()
    tmp = tmp_path_factory.mktemp('base_bridge')
    group = ProcessGroup(lease.domain_id, tmp, install=INSTALL, cwd=REPO_ROOT)
    probe = None
    failed_before = request.session.testsfailed
    try:
        group.start('atrv_sim', 'rflex_emulator', params_file=CONFIG / 'sim.yaml',
                    ros_args=['-p', f'device_dir:={tmp}'])
        wait_until(lambda: (tmp / 'rflex').is_symlink(), 20.0, 'the emulated rFLEX device')
        group.start('atrv_base_bridge', 'base_bridge', params_file=CONFIG / 'sim.yaml',
                    ros_args=['-p', f'port:={tmp}/rflex', '-p', f'teleop_hold_s:={HOLD_S}',
                              '-p', f'cmd_timeout_s:={CMD_TIMEOUT_S}',
                              '-p', f'resend_period_s:={RESEND_PERIOD_S}'])
        probe = RosProbe(lease.domain_id)
        rig = Rig(probe, group)
        rig.odom.wait_for(lambda m: True, 20.0, 'first /odom')
        rig.truth.wait_for(lambda m: True, 10.0, 'first ground truth')
        yield rig
    finally:
        if probe is not None:
            probe.close()
        group.stop_all()
        if request.session.testsfailed > failed_before:
            print(group.logs())
        lease.release()


def test_forward_0p3_mps_for_1s_moves_about_0p3_m(rig):
    start = rig.wait_still()
    x0, y0, _ = rig.truth_pose()
    rig.drive(0.3, 0.0, 1.0)
    end = rig.wait_still()
    dx = end.pose.pose.position.x - start.pose.pose.position.x
    # 1 s at 0.3 m/s, less the 0.7 m/s^2 ramp-up, plus the 0.25 s watchdog and the ramp-down
    assert 0.25 < dx < 0.42, dx
    assert abs(end.pose.pose.position.y - start.pose.pose.position.y) < 0.01
    x1, y1, _ = rig.truth_pose()
    assert abs((x1 - x0) - dx) < 0.03, 'odometry agrees with the ground truth'
    assert rig.source.latest().data == 'none'


def test_positive_turn_is_counter_clockwise(rig):
    start = rig.wait_still()
    _, _, yaw_truth0 = rig.truth_pose()
    rig.drive(0.0, 0.5, 1.0)
    end = rig.wait_still()
    dyaw = yaw_of(end) - yaw_of(start)
    assert 0.35 < dyaw < 0.8, dyaw  # REP-103: +z is counter-clockwise seen from above
    assert abs((rig.truth_pose()[2] - yaw_truth0) - dyaw) < 0.05
    # driving forward while turning left goes to +y in the start frame
    start = rig.wait_still()
    rig.drive(0.2, 0.5, 0.8)
    end = rig.wait_still()
    yaw = yaw_of(start)
    dx = end.pose.pose.position.x - start.pose.pose.position.x
    dy = end.pose.pose.position.y - start.pose.pose.position.y
    lateral = -math.sin(yaw) * dx + math.cos(yaw) * dy
    assert lateral > 0.005, lateral


def test_zero_reaches_the_controller_within_timeout_plus_one_resend(rig):
    rig.wait_still()
    last_wall = rig.drive(0.2, 0.0, 0.5)
    zero = rig.setpoint.wait_for(
        lambda m: stamp_s(m) > last_wall and m.velocity[0] == 0.0 and m.velocity[1] == 0.0,
        3.0, 'a zero set point at the emulator')
    delay_s = stamp_s(zero) - last_wall
    # bound: the bridge's watchdog + one resend, plus DDS delivery of the last command
    assert CMD_TIMEOUT_S - 0.06 < delay_s <= CMD_TIMEOUT_S + RESEND_PERIOD_S + 0.06, delay_s
    rig.wait_still()


def test_teleop_overrides_at_once_and_holds_autonomy_off(rig):
    autonomy = Repeater(rig.cmd, 0.2, 0.0)
    teleop = None
    try:
        rig.wait_source('autonomy', 3.0)
        teleop = Repeater(rig.teleop, 0.0, 0.3)
        t_switch = rig.wait_source('teleop', 2.0, after=teleop.first_s or time.monotonic())
        assert t_switch - teleop.first_s < 0.3
        rig.setpoint.wait_for(lambda m: m.velocity[1] > 0.05, 2.0, 'teleop turning the base',
                              after=t_switch)
        time.sleep(0.3)  # the stimulus: the operator's stick stays on a little while
        teleop.stop()
        t_stop = teleop.last_s
        t_back = rig.wait_source('autonomy', HOLD_S + 3.0, after=t_stop)
        assert HOLD_S - 0.1 < t_back - t_stop < HOLD_S + 0.6, t_back - t_stop
        rig.setpoint.wait_for(lambda m: m.velocity[0] > 0.05, 2.0, 'autonomy driving again',
                              after=t_back)
    finally:
        if teleop is not None:
            teleop.stop()
        autonomy.stop()
    rig.wait_still()


def test_rflex_joystick_override_takes_the_base_and_holds_autonomy_off(rig):
    """Someone holds the rFLEX joystick's button (stick centred): the controller ignores the
    host, the bridge says so on /base/active_source and keeps autonomy out for the hold."""
    def hold(held: bool):
        return rig.probe.call('/sim/fault/rflex_joystick', SetBool, SetBool.Request(data=held))

    autonomy = Repeater(rig.cmd, 0.2, 0.0)
    try:
        rig.wait_source('autonomy', 3.0)
        t_hold = time.monotonic()
        assert hold(True).success
        t_js = rig.wait_source('joystick', 2.0, after=t_hold)
        assert t_js - t_hold < 0.6, t_js - t_hold     # one 0.2 s poll, a resend, DDS
        rig.wait_still(timeout_s=5.0)                  # although autonomy keeps publishing
        t_release = time.monotonic()
        assert hold(False).success
        t_back = rig.wait_source('autonomy', HOLD_S + 3.0, after=t_release)
        assert t_back - t_release > HOLD_S - 0.1, t_back - t_release
        rig.setpoint.wait_for(lambda m: m.velocity[0] > 0.05, 2.0, 'autonomy driving again',
                              after=t_back)
    finally:
        hold(False)
        autonomy.stop()
    rig.wait_still()


def test_teleop_lockout_keeps_the_base_stopped(rig):
    """During the hold the controller sees zero even though autonomy keeps publishing."""
    rig.wait_still()
    t_teleop = time.monotonic()
    teleop = Repeater(rig.teleop, 0.0, 0.0)
    rig.wait_source('teleop', 2.0, after=t_teleop)
    teleop.stop()
    t_stop = teleop.last_s
    autonomy = Repeater(rig.cmd, 0.25, 0.0)
    try:
        rig.wait_source('autonomy', HOLD_S + 3.0, after=t_stop)
        during_hold = [m for t, m in rig.setpoint.stamped_since(t_stop)
                       if t_stop < t < t_stop + HOLD_S - 0.1]
        assert during_hold, 'the bridge kept resending during the hold'
        assert all(m.velocity[0] == 0.0 for m in during_hold)
    finally:
        autonomy.stop()
    rig.wait_still()


def test_e_stop_stops_and_latches_until_released(rig):
    autonomy = Repeater(rig.cmd, 0.2, 0.0)
    teleop = None
    try:
        rig.wait_source('autonomy', 3.0)
        rig.setpoint.wait_for(lambda m: m.velocity[0] > 0.1, 3.0, 'driving')
        t_stop = time.monotonic()
        rig.e_stop.publish(Bool(data=True))
        rig.wait_source('e_stop', 1.0, after=t_stop)
        rig.setpoint.wait_for(lambda m: m.velocity[0] == 0.0, 0.5, 'zero at once', after=t_stop)
        t_latched = time.monotonic()
        teleop = Repeater(rig.teleop, 0.3, 0.3)  # nobody can drive through an e-stop
        time.sleep(1.0)  # observation window: the e-stop must hold for this whole second
        latched = rig.setpoint.since(t_latched)
        assert latched, 'the bridge kept resending during the e-stop'
        assert all(m.velocity[0] == 0.0 and m.velocity[1] == 0.0 for m in latched)
        assert rig.source.latest().data == 'e_stop'
        teleop.stop()
        rig.wait_still()
        t_release = time.monotonic()
        rig.e_stop.publish(Bool(data=False))
        rig.wait_source('autonomy', 3.0, after=t_release)
        rig.setpoint.wait_for(lambda m: m.velocity[0] > 0.05, 3.0, 'driving after release',
                              after=t_release)
    finally:
        if teleop is not None:
            teleop.stop()
        autonomy.stop()
        rig.e_stop.publish(Bool(data=False))
    rig.wait_still()


def test_non_finite_commands_rejected_counted_and_harmless(rig):
    rig.wait_still()
    t0 = time.monotonic()
    for bad in (math.nan, math.inf, -math.inf):
        rig.cmd.publish(twist(bad, 0.0))
        rig.teleop.publish(twist(0.0, bad))
    rig.diag.wait_for(    # each of the six, on /cmd_vel and /teleop/cmd_vel
        lambda m: bridge_status(m) is not None
        and int(bridge_status(m)[2].get('commands_rejected_non_finite', 0)) == 6,
        5.0, 'rejections counted in /diagnostics', after=t0)
    since = rig.setpoint.since(t0)
    assert since, 'the bridge kept resending'
    assert all(m.velocity[0] == 0.0 and m.velocity[1] == 0.0 for m in since)
    assert rig.alive()


def test_dropped_replies_show_as_stale_odometry(rig):
    assert rig.probe.call('/sim/fault/rflex_drop_replies', SetBool,
                          SetBool.Request(data=True)).success
    t0 = time.monotonic()
    try:
        rig.diag.wait_for(lambda m: bridge_status(m) is not None
                          and bridge_status(m)[0] == 2 and 'odometry' in bridge_status(m)[1],
                          5.0, 'stale odometry reported', after=t0)
    finally:
        assert rig.probe.call('/sim/fault/rflex_drop_replies', SetBool,
                              SetBool.Request(data=False)).success
    t1 = time.monotonic()
    rig.odom.wait_for(lambda m: True, 3.0, 'odometry back', after=t1)
    rig.diag.wait_for(lambda m: bridge_status(m) is not None and bridge_status(m)[0] < 2,
                      5.0, 'healthy again', after=t1)


def test_garbage_and_vanishing_port_no_crash_odometry_resumes(rig):
    def errors(msg):
        st = bridge_status(msg)
        if st is None:
            return None
        return sum(int(st[2].get(k, 0)) for k in
                   ('checksum_errors', 'framing_errors', 'bytes_discarded'))

    base = rig.diag.wait_for(lambda m: errors(m) is not None, 5.0, 'bridge diagnostics')
    before = errors(base)
    for _ in range(3):
        assert rig.probe.call('/sim/fault/rflex_garbage', Trigger).success
    t_garbage = time.monotonic()
    rig.diag.wait_for(lambda m: (errors(m) or 0) > before, 5.0, 'line errors in /diagnostics',
                      after=t_garbage)
    rig.odom.wait_for(lambda m: True, 2.0, 'odometry after garbage', after=time.monotonic())

    req = SetBool.Request(data=False)
    t_closing = time.monotonic()
    assert rig.probe.call('/sim/fault/rflex_port', SetBool, req).success
    t_closed = time.monotonic()
    down = rig.diag.wait_for(
        lambda m: bridge_status(m) and bridge_status(m)[2].get('connected') == 'False',
        5.0, 'the bridge reporting the port down', after=t_closed)
    assert bridge_status(down)[0] == 2  # ERROR
    rig.wait_source('link_lost', 2.0, after=t_closing)
    assert rig.alive()
    assert rig.probe.call('/sim/fault/rflex_port', SetBool, SetBool.Request(data=True)).success
    t_open = time.monotonic()
    rig.diag.wait_for(
        lambda m: bridge_status(m) and bridge_status(m)[2].get('connected') == 'True'
        and int(bridge_status(m)[2]['disconnects']) >= 1, 6.0, 'reconnected', after=t_open)
    first = rig.odom.wait_for(lambda m: True, 5.0, 'odometry resumes', after=t_open)
    p0 = first.pose.pose.position
    rig.drive(0.2, 0.0, 0.6)
    p1 = rig.wait_still().pose.pose.position
    assert math.hypot(p1.x - p0.x, p1.y - p0.y) > 0.05, 'driving works after the reconnect'
    assert rig.alive()


def test_e_stop_brakes_once_still_and_the_brake_survives_a_reconnect(rig):
    autonomy = Repeater(rig.cmd, 0.4, 0.0)
    try:
        rig.setpoint.wait_for(lambda m: m.velocity[0] > 0.3, 3.0, 'driving')
        t_stop = time.monotonic()
        rig.e_stop.publish(Bool(data=True))
        rig.diag.wait_for(lambda m: emulator_brake_on(m), 4.0, 'the brake set', after=t_stop)
        braked = rig.diag.wait_for(
            lambda m: bridge_status(m) and bridge_status(m)[2]['last_stop_cause'] == 'e_stop'
            and bridge_status(m)[2]['last_stop_brake_reason'] != 'none', 3.0,
            'how the brake came', after=t_stop)
        assert bridge_status(braked)[2]['last_stop_brake_reason'] == 'stopped'
        sent = [list(m.velocity) for m in rig.setpoint.since(t_stop)]
        after_zero = sent[sent.index([0.0, 0.0]):]    # what was in flight before may precede
        assert after_zero and all(v == [0.0, 0.0] for v in after_zero)
        assert rig.probe.call('/sim/fault/rflex_port', SetBool, SetBool.Request(data=False))
        assert rig.probe.call('/sim/fault/rflex_port', SetBool, SetBool.Request(data=True))
        t_open = time.monotonic()
        rig.diag.wait_for(
            lambda m: bridge_status(m) and bridge_status(m)[2].get('connected') == 'True'
            and bridge_status(m)[2]['link_lost'] == 'False', 6.0, 'reconnected', after=t_open)
        after = rig.diag.wait_for(lambda m: emulator_brake_on(m) is not None, 3.0,
                                  'the emulator after the reconnect', after=time.monotonic())
        assert emulator_brake_on(after), 'a reconnect must not release a latched brake'
        assert rig.source.latest().data == 'e_stop'
        t_release = time.monotonic()
        rig.e_stop.publish(Bool(data=False))
        rig.diag.wait_for(lambda m: emulator_brake_on(m) is False, 3.0, 'the brake released',
                          after=t_release)
        rig.wait_source('autonomy', 3.0, after=t_release)
    finally:
        autonomy.stop()
        rig.e_stop.publish(Bool(data=False))
    rig.wait_still()


def test_bumper_stops_latches_publishes_and_is_cleared_by_the_e_stop_release(rig):
    autonomy = Repeater(rig.cmd, 0.2, 0.0)
    try:
        rig.wait_source('autonomy', 3.0)
        t_bump = time.monotonic()
        assert rig.probe.call('/sim/fault/rflex_bumper', SetBool, SetBool.Request(data=True))
        rig.wait_source('bumper', 1.0, after=t_bump)
        rig.bumper.wait_for(lambda m: m.data, 1.0, '/base/bumper pressed', after=t_bump)
        rig.setpoint.wait_for(lambda m: m.velocity[0] == 0.0, 0.5, 'zero', after=t_bump)
        assert rig.probe.call('/sim/fault/rflex_bumper', SetBool, SetBool.Request(data=False))
        t_let_go = time.monotonic()
        rig.bumper.wait_for(lambda m: not m.data, 1.0, '/base/bumper let go', after=t_let_go)
        latched = rig.diag.wait_for(
            lambda m: bridge_status(m) and bridge_status(m)[2]['bumpers'] == '0x0000', 3.0,
            'the bridge seeing the bumper clear', after=t_let_go)
        assert bridge_status(latched)[2]['bumper_latched'] == 'True'
        assert bridge_status(latched)[0] == 1 and 'bumper' in bridge_status(latched)[1]
        held = rig.setpoint.since(t_let_go)
        assert held and all(m.velocity[0] == 0.0 for m in held), 'latched after the let-go'
        assert rig.source.latest().data == 'bumper'
        t_release = time.monotonic()
        rig.e_stop.publish(Bool(data=False))
        rig.wait_source('autonomy', 3.0, after=t_release)
    finally:
        autonomy.stop()
        rig.probe.call('/sim/fault/rflex_bumper', SetBool, SetBool.Request(data=False))
    rig.wait_still()
