"""The whole simulated stack for acceptance tests: sim_world + arm_driver + base_bridge +
door_opener (+ trial_recorder, trial_watchdog), each a real process on the test's domain,
from config/sim.yaml.

The parts' settings that must agree (the door's pose vs. the robot's spawn, the object, the
device paths in the test's own directory) come from `trial_stack.stack_parameters`, the same
function `door_trials demo` uses, so the tests run the stack the demo runs. Usage:

    stack = FullStack(procs, probe, tmp_path, door_opener={'object_profile': 'cage'}).start()
    result = stack.run_trial(timeout_s=90)
    assert stack.truth_max('door_hinge') >= stack.target
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String
from std_srvs.srv import Trigger

from atrv_common.profiles import load_objects
from atrv_trials.trial_stack import (
    NOT_READY,
    START,
    START_FROM_GRASP,
    ros_param_args,
    sim_at_grasp,
    stack_parameters,
)
from door_opening_behavior.conversions import status_values
from door_opening_behavior.kinematics import success_threshold
from rosharness import CONFIG, WaitTimeout, latched_qos, wait_until

PARAMS_FILE = CONFIG / 'sim.yaml'


class FullStack:
    PARTS = (('sim_world', 'atrv_sim'), ('arm_driver', 'clutch_arm_driver'),
             ('base_bridge', 'atrv_base_bridge'), ('door_opener', 'door_opening_behavior'))

    def __init__(self, procs, probe, tmp_path: Path, *, door_opener: dict | None = None,
                 extra: dict[str, dict] | None = None, recorder: bool = False,
                 watchdog: bool = False) -> None:
        self.procs, self.probe, self.tmp = procs, probe, Path(tmp_path)
        overrides = {k: dict(v) for k, v in (extra or {}).items()}
        overrides.setdefault('door_opener', {}).update(door_opener or {})
        parts = list(self.PARTS)
        if recorder:
            parts.append(('trial_recorder', 'atrv_recorder'))
            overrides.setdefault('trial_recorder', {})['output_dir'] = str(self.tmp / 'bags')
        if watchdog:
            parts.append(('trial_watchdog', 'atrv_bringup'))
        self.parts = parts
        self.proc: dict[str, object] = {}
        self.params = stack_parameters(PARAMS_FILE, overrides, self.tmp / 'dev')
        self.object_name = self.params['sim_world']['object']
        profile = load_objects(CONFIG / 'doors.yaml')[self.object_name]
        self.object_joint = 'drawer_slide' if profile.kind == 'drawer' else 'door_hinge'
        self.target = success_threshold(profile)
        self.trial_started = math.inf

    def start(self, timeout_s: float = 40.0) -> FullStack:
        p = self.probe
        self.phases = p.subscribe('/door_opening/phase', String, latched_qos())
        self.results = p.subscribe('/door_opening/result', DiagnosticStatus, latched_qos())
        self.truth = p.subscribe('/sim/ground_truth', JointState, keep=20000)
        self.engaged = p.subscribe('/arm/clutch/engaged', Bool, latched_qos())
        self.source = p.subscribe('/base/active_source', String)
        self.odom = p.subscribe('/odom', Odometry, keep=2000)
        self.diagnostics = p.subscribe('/diagnostics', DiagnosticArray, keep=2000)
        for label, pkg in self.parts:
            self.proc[label] = self.procs.start(
                pkg, label, params_file=PARAMS_FILE,
                ros_args=ros_param_args(self.params.get(label, {})))
            if label == 'sim_world':   # the drivers open the device links at configure
                dev = Path(self.params['sim_world']['device_dir'])
                wait_until(lambda d=dev: all((d / n).exists() for n in ('rflex', 'can0',
                                                                         'firmata')),
                           timeout_s, 'sim_world device links')
        for label, _ in self.parts:
            p.wait_for_node('/' + label, timeout_s=timeout_s)
        self.phases.wait_for(lambda m: m.data == 'idle', timeout_s, 'door_opener idle')
        if any(label == 'trial_recorder' for label, _ in self.parts):
            # the recorder follows the phases: a trial started before its subscription matched
            # would go unrecorded (it reports the phase it last received on /diagnostics)
            self.diagnostics.wait_for(
                lambda m: any(s.name == 'trial_recorder' and
                              {kv.key: kv.value for kv in s.values}.get('last_phase') == 'idle'
                              for s in m.status),
                timeout_s, 'trial_recorder following /door_opening/phase')
        return self

    def start_trial(self, ready_timeout_s: float = 60.0) -> str:
        """/door_opening/start, retried (bounded) while door_opener says it is not ready yet
        (odometry not flowing, arm still homing); returns its message."""
        ok, message = self.call_start(START, NOT_READY[START], ready_timeout_s)
        assert ok, message
        return message

    def call_start(self, service: str, not_ready: tuple[str, ...],
                   ready_timeout_s: float = 60.0) -> tuple[bool, str]:
        """A start service (Trigger), retried (bounded) while door_opener's refusal begins
        with one of `not_ready`; (success, message) of the last reply. `trial_started` is set
        when it started."""
        replies, calls = [], []

        def accepted():
            t_call = time.monotonic()
            calls.append(t_call)
            try:
                replies.append(self.probe.call(service, Trigger, timeout_s=10))
            except WaitTimeout:
                # not safe to resend: judge a lost reply by door_opener leaving 'idle'
                began = [m.data for _, m in self.phases.stamped_since(t_call)
                         if m.data != 'idle']
                if not began:
                    raise
                replies.append(Trigger.Response(success=True, message=f'(reply lost; {began[0]})'))
            return replies[-1].success or not replies[-1].message.startswith(not_ready)
        try:
            wait_until(accepted, ready_timeout_s, 'door_opener ready to start', poll_s=0.2)
        except AssertionError as exc:
            last = replies[-1].message if replies else 'none'
            raise AssertionError(f'{exc}; last refusal: {last}') from None
        if replies[-1].success:
            self.trial_started = calls[-1]
        return replies[-1].success, replies[-1].message

    def wait_phase(self, phase: str, timeout_s: float) -> float:
        """Monotonic time the phase was first seen since the trial started; an abort on the way
        fails at once with door_opener's reason and what /odom looked like from here."""
        ts, msg = self.phases.wait_for_stamped(lambda m: m.data in (phase, 'aborted'),
                                               timeout_s, f'phase {phase}',
                                               after=self.trial_started)
        if msg.data != phase:
            try:
                reason = self.wait_result(15.0).get('reason', '?')
            except WaitTimeout:
                reason = 'no result within 15 s'
            raise AssertionError(f'aborted before {phase}: {reason}; {self.odom_gaps(ts)}')
        return ts

    def odom_gaps(self, until: float, window_s: float = 3.0) -> str:
        """The longest /odom inter-arrival gaps seen by the test's own probe before `until`:
        tells a bridge that stopped publishing from a subscriber that stopped reading."""
        stamps = [t for t, _ in self.odom.stamped_since(until - window_s) if t <= until]
        if len(stamps) < 2:
            return f'/odom: {len(stamps)} messages in the {window_s:.0f} s before'
        gaps = sorted(((b - a, a - until) for a, b in zip(stamps, stamps[1:])), reverse=True)
        top = ', '.join(f'{g:.2f} s at {at:+.2f} s' for g, at in gaps[:3])
        return (f'/odom at the test probe: {len(stamps)} messages in the {window_s:.0f} s '
                f'before, longest gaps {top}, last {stamps[-1] - until:+.2f} s')

    def wait_result(self, timeout_s: float) -> dict[str, str]:
        msg = self.results.wait_for(lambda m: True, timeout_s, 'trial result',
                                    after=self.trial_started)
        return status_values(msg)

    def run_trial(self, timeout_s: float = 90.0) -> dict[str, str]:
        self.start_trial()
        return self.wait_result(timeout_s)

    # -- ground truth --------------------------------------------------------------------------
    def truth_since(self, t: float) -> list[tuple[float, dict[str, float], dict[str, float]]]:
        """(arrival time, positions, velocities) of /sim/ground_truth since t."""
        return [(ts, dict(zip(m.name, m.position)), dict(zip(m.name, m.velocity)))
                for ts, m in self.truth.stamped_since(t)]

    def truth_max(self, joint: str, since: float | None = None) -> float:
        rows = self.truth_since(self.trial_started if since is None else since)
        return max((pos[joint] for _, pos, _ in rows), default=-math.inf)

    def wait_at_rest(self, timeout_s: float, after: float | None = None,
                     **tolerances: float) -> float:
        """Arrival time of the first ground-truth sample at or after `after` (default: now)
        that is `at_rest` (same tolerances)."""
        t, _ = self.truth.wait_for_stamped(lambda m: at_rest(m, **tolerances), timeout_s,
                                           'base and arm at rest (ground truth)',
                                           after=time.monotonic() if after is None else after)
        return t


CLUTCHED_JOINTS = ('base_yaw_joint', 'wrist_yaw_joint')


FROM_GRASP = START_FROM_GRASP
FROM_GRASP_NOT_READY = NOT_READY[START_FROM_GRASP]


def placed_at_grasp(theta3_0_rad: float = math.radians(30.0),
                    gamma_rad: float = math.radians(60.0)) -> dict[str, dict]:
    """The robot spawned on the handle plate (`sim_at_grasp`): a test that is not about the
    approach starts there, with FROM_GRASP."""
    return sim_at_grasp(theta3_0_rad, gamma_rad)


def sample_speed_mps(msg: JointState) -> float:
    """base_speed_mps of one ground-truth sample."""
    return base_speed_mps(dict(zip(msg.name, msg.position)), dict(zip(msg.name, msg.velocity)))


def at_rest(msg: JointState, base_tolerance: float = 0.02, joint_tolerance: float = 0.05,
            joints: Sequence[str] = CLUTCHED_JOINTS) -> bool:
    """A ground-truth sample with the base (m/s, rad/s) and `joints` (rad/s) still."""
    vel = dict(zip(msg.name, msg.velocity))
    return (abs(sample_speed_mps(msg)) < base_tolerance and abs(vel['base_yaw']) < base_tolerance
            and all(abs(vel[j]) < joint_tolerance for j in joints))


def base_speed_mps(pos: dict[str, float], vel: dict[str, float]) -> float:
    """Forward speed of base_link (ground truth) along its heading."""
    yaw = pos['base_yaw']
    return vel['base_x'] * math.cos(yaw) + vel['base_y'] * math.sin(yaw)


def magnet_error_m(pos: dict[str, float], robot, model, object_joint: str) -> float:
    """Distance between where the paper's chain puts the magnet and where the handle plate is,
    both from ground truth: base pose and joints (taken as the paper's theta4 = base_yaw_joint,
    theta3 = wrist_yaw_joint) vs. the door angle (theta1 = door_hinge) or drawer travel.

    Any sign convention that disagrees between sim_world and the kinematics shows up as
    centimetres to decimetres here; a holding grasp is a few millimetres."""
    px, py, phi = robot.platform_pose(pos['base_x'], pos['base_y'], pos['base_yaw'])
    theta4, theta3 = pos['base_yaw_joint'], pos['wrist_yaw_joint']
    a, h, k = model.arm.arm_m, model.arm.hand_m, model.knob_m
    t13 = phi - theta4                        # arm link heading (theta1 + theta3)
    wx, wy = px + a * math.sin(t13), py - a * math.cos(t13)
    hand = t13 - theta3                       # hand heading (theta1 + hand tilt)
    mx, my = wx + h * math.sin(hand), wy - h * math.cos(hand)
    opening = pos[object_joint]
    if object_joint == 'drawer_slide':
        plate = (0.0, k + opening)
    else:
        d = model.radius_m
        plate = (d * math.cos(opening) - k * math.sin(opening),
                 d * math.sin(opening) + k * math.cos(opening))
    return math.hypot(mx - plate[0], my - plate[1])
