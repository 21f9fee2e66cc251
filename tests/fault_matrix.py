"""The fault matrix: one fault injected into the whole simulated stack per row, and what the
robot did about it, measured from the simulator's ground truth and events.

Each row starts the stack with the robot placed at the grasp (sim_world's `start_mode: grasp`,
magnet on the human door's plate at theta3(0) 30 deg, gamma 60 deg), so a drive_away fault does
not pay for the approach; starts the trial with `/door_opening/start_from_grasp`; injects the
fault once the base drives at `INJECT_AT_MPS` (ground truth); and measures:
- the time from the injection to the base at rest (ground truth, `STOPPED_MPS`);
- whether the grasp was held until then: no magnet release or breakaway event (`/sim/events`)
  before the base was at rest, and every release at a base speed below `STOPPED_MPS`;
- the result's outcome, reason and `aborted_in`; the trial's bag, read by both independent
  readers.
A row may also check something on the fresh stack before its trial (`before_start`, which must
leave the stack as it found it): the start under the teleop hold is one.

`tests/test_fault_matrix.py` runs the rows as a parametrised test; `bench/bench_fault_matrix.py`
prints their figures. A new fault is a new `FaultRow` in `ROWS`.
"""

from __future__ import annotations

import math
import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from geometry_msgs.msg import Twist
from stack import FROM_GRASP, FROM_GRASP_NOT_READY, FullStack, placed_at_grasp, sample_speed_mps
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from atrv_testing.trial_bag_readers import read_with_mcap_ros2, read_with_rosbags
from rosharness import WaitTimeout, wait_until

INJECT_AT_MPS = 0.3
STOPPED_MPS = 0.02
CLEANUP_TIMEOUT_S = 5.0      # door_opener's abort_cleanup_timeout_s in the matrix


@dataclass(frozen=True)
class FaultRow:
    name: str
    phase: str                                  # the phase the fault is injected in
    inject: Callable[[FullStack], None]
    cause: str                                  # the result's reason begins with this
    stopped_within_s: float                     # base at rest this long after the injection
    released: bool                              # magnet released (once stopped), or held
    before_start: Callable[[FullStack], str] | None = None


@dataclass
class RowFigures:
    name: str
    phase: str
    stopped_after_s: float | None
    grasp_held_until_stopped: bool
    released_at_mps: list[float]
    outcome: str
    reason: str
    aborted_in: str
    unresolved: str
    bag: str                                    # 'readable (N topics)' or why not
    before_start: str = ''


def _process(stack: FullStack, label: str):
    return next(p for p in stack.procs.procs if p.name == label and p.alive())


def kill(label: str) -> Callable[[FullStack], None]:
    def inject(stack: FullStack) -> None:
        proc = _process(stack, label)
        os.kill(proc.pid, signal.SIGKILL)
        wait_until(lambda: not proc.alive(), 5.0, f'{label} killed')
    return inject


def sim_switch(service: str, value: bool) -> Callable[[FullStack], None]:
    def inject(stack: FullStack) -> None:
        reply = stack.probe.call(service, SetBool, SetBool.Request(data=value), timeout_s=5.0)
        assert reply.success, reply.message
    return inject


def start_under_teleop_hold(stack: FullStack) -> str:
    """Teleop drives (a zero twist) until the bridge selects it, then lets go: while its hold
    lasts (2 s, as the bridge's), the start is refused, saying teleop, and nothing starts."""
    # door_opener must have heard the bridge for a while (matched, odometry flowing) to know
    # of the teleop at all: /odom at the probe for 2 s
    t_first, _ = stack.odom.wait_for_stamped(lambda m: True, 30.0, '/odom')
    stack.odom.wait_for(lambda m: True, 5.0, '/odom for 2 s', after=t_first + 2.0)
    pub = stack.probe.publisher('/teleop/cmd_vel', Twist)
    t0 = time.monotonic()

    def teleop_selected() -> bool:
        pub.publish(Twist())
        return any(m.data == 'teleop' for m in stack.source.since(t0))
    wait_until(teleop_selected, 15.0, 'teleop selected', poll_s=0.05)
    stack.source.wait_for(lambda m: m.data != 'teleop', 3.0, 'teleop let go',
                          after=time.monotonic())
    replies = []

    def answered() -> bool:
        replies.append(stack.probe.call(FROM_GRASP, Trigger, timeout_s=5.0))
        return replies[-1].success or not replies[-1].message.startswith(FROM_GRASP_NOT_READY)
    wait_until(answered, 2.0, 'a start refused for more than readiness', poll_s=0.1)
    reply = replies[-1]
    assert not reply.success and 'teleop' in reply.message, reply.message
    assert stack.phases.latest().data == 'idle'
    return reply.message


ROWS = (
    FaultRow('base_bridge SIGKILL', 'drive_away', kill('base_bridge'), 'lost base link',
             stopped_within_s=2.5, released=False),
    FaultRow('rflex port closed', 'drive_away', sim_switch('/sim/fault/rflex_port', False),
             'lost base link', stopped_within_s=2.5, released=False),
    FaultRow('arm_driver SIGKILL', 'drive_away', kill('arm_driver'), 'arm driver gone',
             stopped_within_s=2.5, released=False),
    FaultRow('silent CAN module', 'drive_away', sim_switch('/sim/fault/silent_module', True),
             'arm module fault', stopped_within_s=2.0, released=True,
             before_start=start_under_teleop_hold),
    FaultRow('CAN adapter lost', 'drive_away', sim_switch('/sim/fault/can_port', False),
             'CAN interface lost', stopped_within_s=2.0, released=True),
)


def matrix_stack(procs, probe, tmp_path: Path) -> FullStack:
    return FullStack(
        procs, probe, tmp_path, recorder=True,
        door_opener={'object_profile': 'human', 'drive_speed_mps': 0.5,
                     'drive_accel_mps2': 0.7, 'abort_cleanup_timeout_s': CLEANUP_TIMEOUT_S},
        extra=placed_at_grasp(),
    ).start()


def run_row(procs, probe, tmp_path: Path, row: FaultRow) -> RowFigures:
    stack = matrix_stack(procs, probe, tmp_path)
    events = probe.subscribe('/sim/events', String)
    before = row.before_start(stack) if row.before_start else ''
    # a row that checked the teleop hold waits it out here
    ok, message = stack.call_start(FROM_GRASP, FROM_GRASP_NOT_READY + ('base is held by teleop',))
    assert ok, message
    t_phase = stack.wait_phase(row.phase, 15.0)
    stack.truth.wait_for(lambda m: sample_speed_mps(m) >= INJECT_AT_MPS, 5.0,
                         f'base at {INJECT_AT_MPS} m/s', after=t_phase)
    t_fault = time.monotonic()
    row.inject(stack)
    result = stack.wait_result(CLEANUP_TIMEOUT_S + 12.0)
    try:   # a result can come before the base stopped (nothing left to undo)
        t_stop = stack.truth.wait_for_stamped(_base_still, row.stopped_within_s + 2.0,
                                              'base at rest', after=t_fault)[0]
    except WaitTimeout:
        t_stop = None
    truth = [(t, sample_speed_mps(m), m) for t, m in stack.truth.stamped_since(t_fault)]
    grasp_events = [(t, m.data) for t, m in events.stamped_since(t_fault)
                    if m.data.startswith(('grasp: released', 'breakaway'))]
    speeds = [_speed_at(truth, t) for t, _ in grasp_events]
    held = (t_stop is not None and all(t >= t_stop for t, _ in grasp_events)
            and all(abs(v) < STOPPED_MPS for v in speeds))
    return RowFigures(
        name=row.name, phase=row.phase,
        stopped_after_s=None if t_stop is None else t_stop - t_fault,
        grasp_held_until_stopped=held, released_at_mps=speeds,
        outcome=result['outcome'], reason=result['reason'], aborted_in=result['aborted_in'],
        unresolved=result['unresolved'], bag=_bag(Path(tmp_path) / 'bags'),
        before_start=before)


def _base_still(msg) -> bool:
    vel = dict(zip(msg.name, msg.velocity))
    return abs(sample_speed_mps(msg)) < STOPPED_MPS and abs(vel['base_yaw']) < 0.05


def _speed_at(truth, t_s: float) -> float:
    """Base speed of the last ground-truth sample at or before t_s."""
    before = [v for t, v, _ in truth if t <= t_s]
    return before[-1] if before else math.nan


def _bag(folder: Path, timeout_s: float = 6.0) -> str:
    """'readable (N topics)' once the trial's bag opens with both readers, else the error."""
    last = ['no bag written']

    def readable() -> bool:
        bags = sorted(folder.glob('*.mcap'))
        if not bags:
            return False
        try:
            topics, _, _ = read_with_mcap_ros2(bags[-1])
            read_with_rosbags(bags[-1])
        except Exception as exc:  # still being written, or unreadable: say which
            last[0] = f'{type(exc).__name__}: {exc}'
            return False
        if '/door_opening/result' not in topics:   # closed only after the result
            last[0] = f'readable, no result yet ({len(topics)} topics)'
            return False
        last[0] = f'readable ({len(topics)} topics)'
        return True
    try:
        wait_until(readable, timeout_s, 'the bag readable', poll_s=0.5)
    except (AssertionError, WaitTimeout):
        pass
    return last[0]
