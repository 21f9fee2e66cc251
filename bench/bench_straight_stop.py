#!/usr/bin/env python3
"""door_opener's straight drive-away on the MuJoCo world in process, in simulated time.

The ROS-free Sequencer ticks at 50 Hz against the world's plants from the grasp pose: /odom as
a 10 Hz sample-and-hold of the base's true pose, the base's speed ramping toward the command
at the rFLEX emulator's 1 m/s^2, the arm's clutch pins, magnet and grasp sensor through the arm
plant. What the full-stack sweep measures, without the processes, the wire protocols or the
machine's load: for each reachable human-door pose of the paper, how far short of the
kinematic limit of the grasp the base took the drive stopped, and whether the magnet held.

    python bench/bench_straight_stop.py [--speed 0.3] [--accel 0.5] [--door human] [--success]
        [--creep MPS] [--poses 60/0 90/0]
"""

import argparse
import math
from collections import deque
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from atrv_common.profiles import load_object, load_robot_geometry  # noqa: E402
from atrv_sim.world import CLUTCHED_JOINTS, World, grasp_start_pose  # noqa: E402
from door_opening_behavior.approach import Pose2D  # noqa: E402
from door_opening_behavior.door_estimator import (  # noqa: E402
    plan_trial,
    straight_end_from_grasp,
    unreachable_reason,
)
from door_opening_behavior.kinematics import load_robot, model_for  # noqa: E402
from door_opening_behavior.planner import PAPER_ANGLES_RAD  # noqa: E402
from door_opening_behavior.sequencer import (  # noqa: E402
    Observation,
    OdomSample,
    Sequencer,
    SequencerConfig,
)

# door_opener's tick, base_bridge's odometry period, and the bridge's ramps (sim.yaml's
# max_accel_mps2 and max_turn_accel_radps2): the base follows the commands as on the stack
TICK_S, ODOM_S, BASE_ACCEL, BASE_TURN_ACCEL = 0.02, 0.1, 1.0, 2.6


class Done:
    def __init__(self, ok=True, message='ok'):
        self._r = (ok, message)

    def done(self):
        return True

    def result(self):
        return self._r


class WorldRobot:
    """The sequencer's RobotInterface on a World (the base in the door frame = odom).

    `odom_delay_s`: each odometry sample reports the base as it was that long before it arrives
    (the stack's serial, bridge and DDS hops); `cmd_delay_s`: a drive command reaches the base
    that long after it is sent. Both are rounded to whole ticks."""

    def __init__(self, world: World, odom_delay_s: float = 0.0, cmd_delay_s: float = 0.0) -> None:
        self.world, self.arm, self.base = world, world.arm, world.base
        self.cmd = (0.0, 0.0)
        # the last commands sent and base states, each as many ticks long as its delay (+1)
        self._sent: deque[tuple[float, float]] = deque(
            maxlen=1 + max(0, round(cmd_delay_s / TICK_S)))
        self._history: deque[tuple[Pose2D, float, float]] = deque(
            maxlen=1 + max(0, round(odom_delay_s / TICK_S)))
        self.v = self.w = 0.0
        self.now_s = 0.0
        self.odom = None
        self.next_odom_s = 0.0
        self.source = 'none'

    def pose(self) -> Pose2D:
        q, w = self.world.data.qpos, self.world
        return Pose2D(q[w.qadr('base_x')], q[w.qadr('base_y')], q[w.qadr('base_yaw')])

    def drive(self, speed_mps, turn_rate_radps):
        self._sent.append((speed_mps, turn_rate_radps))
        self.source = 'autonomy'

    def move_arm(self, positions_rad, duration_s):
        for j, a in positions_rad.items():
            self.arm.drive_motor(j, a)

    def set_clutch_engaged(self, engaged):
        for j in CLUTCHED_JOINTS:
            self.arm.set_pin_retracted(j, not engaged)
        return Done()

    def set_gripper_attached(self, attached):
        self.arm.set_magnet(attached)
        return Done()

    def halt_arm(self):
        return Done()

    def step(self) -> None:
        if len(self._sent) == self._sent.maxlen:
            self.cmd = self._sent[0]
        for _ in range(int(TICK_S / self.world.dt_s)):
            step, turn_step = BASE_ACCEL * self.world.dt_s, BASE_TURN_ACCEL * self.world.dt_s
            self.v += max(-step, min(step, self.cmd[0] - self.v))
            self.w += max(-turn_step, min(turn_step, self.cmd[1] - self.w))
            self.base.drive(self.v, self.w)
            self.world.step(1)
        self.now_s += TICK_S
        self._history.append((self.pose(), self.v, self.w))
        if self.now_s >= self.next_odom_s:
            pose, v, w = self._history[0]
            self.odom = OdomSample(pose, v, w, self.now_s)
            self.next_odom_s += ODOM_S

    def observe(self) -> Observation:
        engaged = all(self.arm.pin_locked(j) for j in CLUTCHED_JOINTS)
        pins_out = not any(self.arm.pin_locked(j) for j in CLUTCHED_JOINTS)
        joints = {j: (self.arm.joint_angle_rad(j) if engaged else math.nan)
                  for j in ('base_yaw_joint', 'wrist_yaw_joint')}
        joints['wrist_pitch_joint'] = self.arm.joint_angle_rad('wrist_pitch_joint')
        return Observation(self.now_s, self.odom, joints,
                           True if engaged else (False if pins_out else None),
                           self.source, False, self.arm.grasp_attached())


def run_pose(profile, geometry, robot, theta3, gamma, speed, accel, target=2.2, **config):
    world = World(geometry, profile, start=grasp_start_pose(geometry, profile, theta3, gamma))
    plan = plan_trial(profile, robot, Pose2D(0.0, 0.0, 0.0), theta3, gamma, speed_mps=speed,
                      accel_mps2=accel, success_target=target)
    bot = WorldRobot(world)
    bot.step()
    config = {'drive_away_timeout_s': 30.0, 'odom_timeout_s': 1.0, **config}
    seq = Sequencer(SequencerConfig(drive_speed_mps=speed, drive_accel_mps2=accel, **config))
    seq.setup(bot)
    ok, msg = seq.start(plan, bot.observe())
    assert ok, msg
    start, peak, result = None, 0.0, None
    for _ in range(int(60 / TICK_S)):
        out = seq.tick(bot.observe())
        if out.phase.value == 'drive_away' and start is None:
            start = bot.pose()
        if out.phase.value == 'drive_away' and bot.arm.grasp_attached():
            peak = max(peak, world.opening())
            travel = math.hypot(bot.pose().x_m - start.x_m, bot.pose().y_m - start.y_m)
        if out.result is not None:
            result = out.result
            break
        bot.step()
    model = model_for(profile, robot.arm)
    end = straight_end_from_grasp(model, robot, theta3, gamma, start, math.pi)
    pred = model.predict_straight(theta3, gamma)
    at = model.opening_after(theta3, gamma, max(0.0, pred.travel_m - max(0.0, end - travel)))
    return result, end - travel, math.degrees(pred.max_opening - at[0]), math.degrees(peak), \
        bot.arm.peak_grasp_force_n


def reachable_poses(model, robot, selection: list[str] | None):
    """The paper's 16 (theta3(0), gamma) poses, or those named in `selection` in degrees
    ('60/0', '31/79': any pose, not only the paper's), that the base can take; a line for each
    one it cannot."""
    poses = ([tuple(math.radians(float(a)) for a in item.split('/')) for item in selection]
             if selection else [(t3, g) for t3 in PAPER_ANGLES_RAD for g in PAPER_ANGLES_RAD])
    for t3, g in poses:
        why = unreachable_reason(model, robot, t3, g)
        if why:
            print(f'{math.degrees(t3):4.0f} {math.degrees(g):4.0f} not run: {why}')
            continue
        yield t3, g


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--speed', type=float, default=0.3)
    ap.add_argument('--accel', type=float, default=0.5)
    ap.add_argument('--door', default='human')
    ap.add_argument('--creep', type=float, default=None, help='workspace_creep_mps')
    ap.add_argument('--success', action='store_true',
                    help="the profile's success target (default: out of reach, 2.2 rad, so "
                         'every drive runs to the workspace limit)')
    ap.add_argument('--poses', nargs='*', default=None, help='e.g. 60/0 90/0')
    args = ap.parse_args()
    config = {} if args.creep is None else {'workspace_creep_mps': args.creep}
    geometry = load_robot_geometry(ROOT / 'config' / 'robot.yaml')
    robot = load_robot(ROOT / 'config' / 'robot.yaml')
    profile = load_object(args.door, ROOT / 'config' / 'doors.yaml')
    model = model_for(profile, robot.arm)
    print(f'{args.door}, {args.speed} m/s, {args.accel} m/s^2, from the grasp pose')
    print(f"{'th3':>4} {'gam':>4} {'outcome':>8} {'short_mm':>8} {'short_deg':>9} "
          f"{'true_deg':>8} {'peak_N':>6}  reason")
    shorts = []
    for t3, g in reachable_poses(model, robot, args.poses):
        res, short_m, short_deg, peak, force = run_pose(profile, geometry, robot, t3, g,
                                                        args.speed, args.accel,
                                                        None if args.success else 2.2,
                                                        **config)
        shorts.append(short_deg)
        print(f'{math.degrees(t3):4.0f} {math.degrees(g):4.0f} {res.outcome:>8} '
              f'{short_m * 1000:8.2f} {short_deg:9.2f} {peak:8.2f} {force:6.0f}  '
              f'{res.reason[:70]}', flush=True)
    print(f'short of the limit from the grasp the base took: {min(shorts):.2f} to '
          f'{max(shorts):.2f} deg')


if __name__ == '__main__':
    main()
