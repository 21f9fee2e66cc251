#!/usr/bin/env python3
"""Door-opening timing: seconds from drive_away start to the success angle, and for the whole
trial, for each object with the planner's start pose (gamma = auto) at 1 m/s and 1 m/s^2.

Until the simulated stack is merged this runs the real sequencer, kinematics and planner
in process on the kinematic fake robot (tests/door_opener_fakes.py; simulated time, 50 Hz
ticks), with and without a first-order base lag. It also prints the sequencer's own cost per
tick (wall time). Goal: <= 2.0 s drive-away for the human door.

    python bench/bench_door_opening.py [--speed 1.0] [--accel 1.0]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tests'))

from door_opener_fakes import FakeRobot, run  # noqa: E402

from door_opening_behavior.approach import Pose2D  # noqa: E402
from door_opening_behavior.door_estimator import plan_trial  # noqa: E402
from door_opening_behavior.kinematics import load_objects, load_robot  # noqa: E402
from door_opening_behavior.sequencer import Sequencer, SequencerConfig  # noqa: E402


def trial(profile, robot_profile, speed, accel, lag_s, theta3=None):
    plan = plan_trial(profile, robot_profile, Pose2D(0.0, 0.0, 0.0), theta3, None,
                      speed_mps=speed, accel_mps2=accel)
    start = plan.grasp_pose.compose(Pose2D(-0.5, 0.2, 0.3))   # a short approach first
    robot = FakeRobot(pose=start, base_lag_s=lag_s)
    seq = Sequencer(SequencerConfig(drive_speed_mps=speed, drive_accel_mps2=accel,
                                    arm_move_duration_s=1.0))
    seq.setup(robot)
    ok, msg = seq.start(plan, robot.observe())
    assert ok, msg
    t_wall = time.perf_counter()
    outputs, result = run(seq, robot)
    per_tick_us = (time.perf_counter() - t_wall) / max(1, len(outputs)) * 1e6
    return plan, result, per_tick_us


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--speed', type=float, default=1.0)
    ap.add_argument('--accel', type=float, default=1.0)
    args = ap.parse_args()
    warnings.simplefilter('ignore', RuntimeWarning)
    objects, robot_profile = load_objects(), load_robot()
    print(f'drive {args.speed} m/s, {args.accel} m/s^2; in-process kinematic fake robot')
    print(f'{"object":8} {"lag_s":>5} {"theta3":>6} {"gamma":>6} {"outcome":8} '
          f'{"to_success_s":>12} {"drive_s":>7} {"trial_s":>7} {"max_open":>9} {"tick_us":>7}')
    for name, profile in objects.items():
        for lag in (0.0, 0.15):
            plan, res, tick_us = trial(profile, robot_profile, args.speed, args.accel, lag)
            unit = plan.opening_unit
            opening = (f'{math.degrees(res.max_opening):6.1f}deg' if unit == 'rad'
                       else f'{res.max_opening * 100:6.1f}cm')
            tts = '-' if res.time_to_success_s is None else f'{res.time_to_success_s:.2f}'
            print(f'{name:8} {lag:5.2f} {math.degrees(plan.theta3_0_rad):6.1f} '
                  f'{math.degrees(plan.gamma_rad):6.1f} {res.outcome:8} {tts:>12} '
                  f'{res.drive_away_s:7.2f} {res.trial_s:7.2f} {opening:>9} {tick_us:7.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
