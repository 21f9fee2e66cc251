"""In-process stand-ins for the robot, for driving the ROS-free sequencer in unit tests and bench.

`FakeRobot` implements the sequencer's `RobotInterface` and is also a tiny world: a unicycle
base that follows the commanded twist (optionally with a first-order lag), arm joints that ramp
to commanded angles, clutch pins and a magnet whose service calls answer after a configurable
number of ticks (refused while the e-stop is latched, as the arm driver does), and optionally a
grasp-contact sensor (`grasp_sensor`; `grasp_lost` makes the plate slip off the magnet). It is a
boundary double: the real arm driver and base bridge are separate processes (tested elsewhere
against the emulators); here we only need their contract.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from door_opening_behavior.approach import Pose2D
from door_opening_behavior.input_watch import HEALTHY, InputHealth
from door_opening_behavior.sequencer import Observation, OdomSample

JOINTS = ('base_yaw_joint', 'wrist_yaw_joint', 'wrist_pitch_joint')
# the fake plan's grasp angles
TARGETS = {'base_yaw_joint': 0.4, 'wrist_yaw_joint': 0.3, 'wrist_pitch_joint': 0.0}


E_STOP_REFUSAL = 'e-stop is latched: refused; the magnet and the clutches hold their state'


class FakeRequest:
    def __init__(self, robot: FakeRobot, ok: bool, message: str, delay_ticks: int,
                 effect=None) -> None:
        self._robot, self._ok, self._msg = robot, ok, message
        self._ready_at = robot.ticks + delay_ticks
        self._effect = effect
        self._applied = False

    def done(self) -> bool:
        if self._robot.ticks >= self._ready_at and not self._applied:
            self._applied = True
            if self._ok and self._effect is not None:
                self._effect()
        return self._applied and self._robot.answer_services

    def result(self) -> tuple[bool, str]:
        return self._ok, self._msg


@dataclass
class FakeRobot:
    pose: Pose2D = field(default_factory=lambda: Pose2D(0.0, 0.0, 0.0))
    base_lag_s: float = 0.0
    joint_rate_radps: float = 2.0
    service_delay_ticks: int = 2
    pin_delay_ticks: int = 3
    reengage_refusals: int = 0        # how many set_engaged(true) calls are refused first
    gripper_fails: bool = False
    answer_services: bool = True
    active_source: str = 'none'
    bridge_lost: bool = False         # the bridge stops selecting autonomy for our commands
    e_stop: bool = False
    odom_alive: bool = True
    grasp_sensor: bool = True         # the driver publishes /arm/gripper/attached
    grasp_lost: bool = False          # the magnet holds nothing (breakaway / weak magnet)
    health: InputHealth = HEALTHY     # what door_opener's input watch reports
    now_s: float = 0.0
    ticks: int = 0

    def __post_init__(self) -> None:
        self.v = 0.0
        self.w = 0.0
        self.cmd = (0.0, 0.0)
        self.cmd_log: list[tuple[float, float, float]] = []   # (t, v, w) of every command
        self.arm_cmd_log: list[dict[str, float]] = []
        self.calls: list[tuple[str, object]] = []
        self.gripper_log: list[tuple[float, bool, float, float]] = []   # (t, on, v, w) per call
        self.joint = {j: 0.0 for j in JOINTS}
        self.joint_target = dict(self.joint)
        self.clutch_engaged = True
        self._pins_goal: bool | None = None
        self._pins_at = 0
        self.magnet = False
        self.halted = 0
        self.teleop_at_s: float | None = None
        self.teleop_cmd = (0.0, 0.0)
        self.joint_override: dict[str, float] = {}
        self._odom_v = 0.0

    # -- RobotInterface ------------------------------------------------------------------------
    def drive(self, speed_mps: float, turn_rate_radps: float) -> None:
        assert math.isfinite(speed_mps) and math.isfinite(turn_rate_radps)
        self.cmd = (speed_mps, turn_rate_radps)
        self.cmd_log.append((self.now_s, speed_mps, turn_rate_radps))
        if self.active_source == 'none' and not self.bridge_lost:
            self.active_source = 'autonomy'

    def move_arm(self, positions_rad: Mapping[str, float], duration_s: float) -> None:
        assert self.clutch_engaged, 'arm commanded with a clutch open'
        self.arm_cmd_log.append(dict(positions_rad))
        self.joint_target.update(positions_rad)

    def set_clutch_engaged(self, engaged: bool) -> FakeRequest:
        self.calls.append(('clutch', engaged))
        if self.e_stop:   # as the arm driver: the latch holds the pins as they are
            return FakeRequest(self, False, E_STOP_REFUSAL, self.service_delay_ticks)
        if engaged and self.reengage_refusals > 0:
            self.reengage_refusals -= 1
            return FakeRequest(self, False, 'joint not back at the lock angle',
                               self.service_delay_ticks)

        def effect() -> None:
            self._pins_goal = engaged
            self._pins_at = self.ticks + self.pin_delay_ticks
        return FakeRequest(self, True, 'ok', self.service_delay_ticks, effect)

    def set_gripper_attached(self, attached: bool) -> FakeRequest:
        self.calls.append(('gripper', attached))
        self.gripper_log.append((self.now_s, attached, self.v, self.w))
        if self.e_stop:   # as the arm driver: the latch holds the magnet as it is
            return FakeRequest(self, False, E_STOP_REFUSAL, self.service_delay_ticks)
        if self.gripper_fails:
            return FakeRequest(self, False, 'firmata write failed', self.service_delay_ticks)

        def effect() -> None:
            self.magnet = attached
        return FakeRequest(self, True, 'ok', self.service_delay_ticks, effect)

    def halt_arm(self) -> FakeRequest:
        self.calls.append(('halt', None))
        self.halted += 1
        self.joint_target = dict(self.joint)
        return FakeRequest(self, True, 'halted', 1)

    # -- world ---------------------------------------------------------------------------------
    def step(self, dt_s: float) -> None:
        self.ticks += 1
        self.now_s += dt_s
        if self.teleop_at_s is not None and self.now_s >= self.teleop_at_s:
            self.active_source = 'teleop'
        if self.e_stop:
            self.active_source = 'e_stop'
        if self.active_source == 'autonomy':
            target = self.cmd
        elif self.active_source == 'teleop':
            target = self.teleop_cmd
        else:
            target = (0.0, 0.0)
        if self.base_lag_s > 0:
            a = min(1.0, dt_s / self.base_lag_s)
            self.v += (target[0] - self.v) * a
            self.w += (target[1] - self.w) * a
        else:
            self.v, self.w = target
        p = self.pose
        yaw = p.yaw_rad + self.w * dt_s
        self.pose = Pose2D(p.x_m + self.v * dt_s * math.cos(p.yaw_rad),
                           p.y_m + self.v * dt_s * math.sin(p.yaw_rad), yaw)
        if self._pins_goal is not None and self.ticks >= self._pins_at:
            self.clutch_engaged = self._pins_goal
            self._pins_goal = None
        if self.clutch_engaged and not self.e_stop:
            for j, target_rad in self.joint_target.items():
                step = self.joint_rate_radps * dt_s
                self.joint[j] += max(-step, min(step, target_rad - self.joint[j]))

    def observe(self) -> Observation:
        joints = dict(self.joint)
        if not self.clutch_engaged:
            joints['base_yaw_joint'] = math.nan
            joints['wrist_yaw_joint'] = math.nan
        joints.update(self.joint_override)
        return Observation(
            now_s=self.now_s,
            odom=(OdomSample(self.pose, self.v, self.w, self.now_s) if self.odom_alive
                  else None),
            joints=joints, clutch_engaged=self.clutch_engaged,
            active_source=self.active_source, e_stop=self.e_stop,
            grasp_attached=(self.magnet and not self.grasp_lost) if self.grasp_sensor else None,
            health=self.health)

    def nonzero_commands_after(self, t_s: float) -> list[tuple[float, float, float]]:
        return [c for c in self.cmd_log if c[0] > t_s and (c[1] != 0.0 or c[2] != 0.0)]


def run(seq, robot: FakeRobot, *, dt_s: float = 0.02, max_s: float = 60.0, until=None,
        each_tick=None):
    """Tick `seq` on `robot` until the trial ends (or `until(out)`); returns (outputs, result)."""
    outputs = []
    result = None
    t_end = robot.now_s + max_s
    while robot.now_s < t_end:
        if until is None and seq.last_result is not None and not seq.busy:
            return outputs, seq.last_result     # finished synchronously (e.g. in abort())
        out = seq.tick(robot.observe())
        outputs.append((robot.now_s, out))
        if out.result is not None:
            result = out.result
        if until is not None and until(out):
            break
        if result is not None and until is None:
            break
        if each_tick is not None:
            each_tick(robot, out)
        robot.step(dt_s)
    return outputs, result


def run_plan_from_grasp(plan, *, speed_mps: float, course_correction: bool):
    """(robot, outputs, result) of a whole trial of `plan` on a fake robot placed at its grasp
    pose with the arm at its targets (the approach then has nothing to do)."""
    from door_opening_behavior.sequencer import Sequencer, SequencerConfig

    robot = FakeRobot(pose=plan.grasp_pose)
    robot.joint.update(plan.arm_targets)
    seq = Sequencer(SequencerConfig(drive_speed_mps=speed_mps,
                                    course_correction=course_correction))
    seq.setup(robot)
    assert seq.start(plan, robot.observe())[0]
    outputs, result = run(seq, robot)
    return robot, outputs, result
