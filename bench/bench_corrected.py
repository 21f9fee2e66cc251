#!/usr/bin/env python3
"""door_opener's course-corrected drive-away on the MuJoCo world in process, in simulated time.

The sequencer of bench_straight_stop.py (50 Hz ticks, 10 Hz sample-and-hold odometry, the base
ramping at 1 m/s^2 and 2.6 rad/s^2 as base_bridge does) with course correction on and the
profile's success target: for each reachable paper pose, the outcome, the ground-truth
largest opening while held, whether the base touched the wall or the leaf, and the simulator's
peak magnet force (peak_N) against the load model (load.py): drive_N on the path the base
drove (at each tick from the true state, on the turn the base is on, at its true speed and
acceleration, a turn ramp included), ratio = peak_N / drive_N, and on the planned corrected
path at the planned speeds with the turn's term (plan_N) and without it (no_turn). What the
full-stack corrected sweep measures, in a fraction of its time and without the machine's load.

    python bench/bench_corrected.py [--speed 0.3] [--accel 0.5] [--door human] [--poses 0/30]
        [--odom-delay-ms 60] [--cmd-delay-ms 40]
"""

import argparse
import math
import sys
from dataclasses import fields
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_straight_stop import TICK_S, WorldRobot, reachable_poses  # noqa: E402

from atrv_common.profiles import load_object, load_robot_geometry  # noqa: E402
from atrv_sim.world import World, grasp_start_pose  # noqa: E402
from door_opening_behavior.approach import Pose2D  # noqa: E402
from door_opening_behavior.corrected import corrected_drive  # noqa: E402
from door_opening_behavior.door_estimator import (  # noqa: E402
    MAGNET_HOLD_FORCE_N,
    course_guards,
    plan_trial,  # noqa: E402
)
from door_opening_behavior.kinematics import load_robot, model_for  # noqa: E402
from door_opening_behavior.load import (  # noqa: E402
    BASE_TURN_ACCEL_RADPS2,
    MAGNET_LOAD_FRACTION,
    ObjectLoad,
    PathProfile,
    ahead_profile,
    corrected_path_profile,
    predicted_peak_force_n,
    speed_limits_mps,
)
from door_opening_behavior.sequencer import Sequencer, SequencerConfig  # noqa: E402


def predicted_force_n(profile, robot, theta3, gamma, speed, accel) -> tuple[float, float]:
    """The load model's peak on the planned corrected path up to the success opening, at the
    speeds its load limit plans: with the turn's term (load.py), and without it."""
    model = model_for(profile, robot.arm)
    path = corrected_drive(model, theta3, gamma, math.inf,
                           **course_guards(model, robot, profile.leaf_width_m)).path
    prof = corrected_path_profile(model, robot, path)
    load = ObjectLoad.of(profile)
    limits = speed_limits_mps(load, prof, MAGNET_LOAD_FRACTION * MAGNET_HOLD_FORCE_N, accel,
                              speed)
    keep = prof.opening <= model.success_rad
    upto = PathProfile(*(np.asarray(getattr(prof, f.name))[keep] for f in fields(prof)))
    return (predicted_peak_force_n(load, upto, limits[keep], accel),
            predicted_peak_force_n(load, upto, limits[keep], accel, turn_accel_radps2=0.0))


def driven_force_n(model, robot, load, world, bot, accel_mps2) -> float:
    """The load model's magnet force where the base is now, on the turn it is on (load.py's
    `ahead_profile` from the true state), at its true speed and acceleration, a turn ramping at
    the base's turn acceleration included."""
    q, w = world.data.qpos, world
    x, y, phi = robot.platform_pose(q[w.qadr('base_x')], q[w.qadr('base_y')],
                                    q[w.qadr('base_yaw')])
    yaw_rate = float(world.data.qvel[w.vadr('base_yaw')])
    curvature = yaw_rate / bot.v if bot.v > 0.05 else 0.0
    ahead = ahead_profile(model, robot, x, y, phi, curvature, world.opening(),
                          bot.arm.joint_angle_rad('wrist_yaw_joint'), 0.1)
    if ahead is None:
        return math.nan
    force = ahead.magnet_force_n(load, bot.v, accel_mps2, BASE_TURN_ACCEL_RADPS2)
    return float(abs(force[0]))


def run_pose(profile, geometry, robot, theta3, gamma, speed, accel, odom_delay_s=0.0,
             cmd_delay_s=0.0, trace=False):
    world = World(geometry, profile, start=grasp_start_pose(geometry, profile, theta3, gamma))
    plan = plan_trial(profile, robot, Pose2D(0.0, 0.0, 0.0), theta3, gamma, speed_mps=speed,
                      accel_mps2=accel, course_correction=True)
    bot = WorldRobot(world, odom_delay_s, cmd_delay_s)
    bot.step()
    seq = Sequencer(SequencerConfig(drive_speed_mps=speed, drive_accel_mps2=accel,
                                    course_correction=True, drive_away_timeout_s=30.0,
                                    odom_timeout_s=1.0))
    seq.setup(bot)
    ok, msg = seq.start(plan, bot.observe())
    assert ok, msg
    model, load = model_for(profile, robot.arm), ObjectLoad.of(profile)
    peak, driven, result, touched = 0.0, 0.0, None, set()
    for _ in range(int(80 / TICK_S)):
        out = seq.tick(bot.observe())
        if out.phase.value == 'drive_away':
            if bot.arm.grasp_attached():
                peak = max(peak, world.opening())
                v_before = bot.v
                bot.step()
                now = driven_force_n(model, robot, load, world, bot, (bot.v - v_before) / TICK_S)
                driven = np.nanmax([driven, now])
                if trace:
                    print(f'  {bot.now_s:6.2f} s  v {bot.cmd[0]:.3f}->{bot.v:.3f} m/s  w '
                          f'{bot.cmd[1]:+.2f}->{bot.w:+.2f} rad/s  opening '
                          f'{math.degrees(world.opening()):5.1f} deg  magnet '
                          f'{bot.arm.grasp_force_n():5.1f} N  model {now:5.1f} N  top '
                          f'{seq.trial.strategy.top_speed_mps():.3f} m/s')
                touched |= {f"{a}:{b}" for a, b in world.collisions}
                continue
            touched |= {f"{a}:{b}" for a, b in world.collisions}
        if out.result is not None:
            result = out.result
            break
        bot.step()
    return result, math.degrees(peak), bot.arm.peak_grasp_force_n, float(driven), sorted(touched)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--speed', type=float, default=0.3)
    ap.add_argument('--accel', type=float, default=0.5)
    ap.add_argument('--door', default='human')
    ap.add_argument('--poses', nargs='*', default=None, help='e.g. 0/30 90/0')
    ap.add_argument('--odom-delay-ms', type=float, default=0.0,
                    help='how old each odometry sample is when it arrives')
    ap.add_argument('--cmd-delay-ms', type=float, default=0.0,
                    help='how long a drive command takes to reach the base')
    ap.add_argument('--trace', action='store_true', help='print every tick of the drive')
    args = ap.parse_args()
    geometry = load_robot_geometry(ROOT / 'config' / 'robot.yaml')
    robot = load_robot(ROOT / 'config' / 'robot.yaml')
    profile = load_object(args.door, ROOT / 'config' / 'doors.yaml')
    model = model_for(profile, robot.arm)
    print(f'{args.door}, course-corrected, {args.speed} m/s, {args.accel} m/s^2, from the grasp '
          f'pose; success at {math.degrees(model.success_rad):.1f} deg; odometry '
          f'{args.odom_delay_ms:.0f} ms and commands {args.cmd_delay_ms:.0f} ms late')
    print(f"{'th3':>4} {'gam':>4} {'outcome':>8} {'true_deg':>8} {'peak_N':>6} {'drive_N':>7} "
          f"{'ratio':>5} {'plan_N':>6} {'no_turn':>7} {'touched':>10}  reason")
    for t3, g in reachable_poses(model, robot, args.poses):
        res, opening, force, driven, touched = run_pose(profile, geometry, robot, t3, g,
                                                        args.speed, args.accel,
                                                        args.odom_delay_ms / 1000.0,
                                                        args.cmd_delay_ms / 1000.0,
                                                        args.trace)
        predicted, no_turn = predicted_force_n(profile, robot, t3, g, args.speed, args.accel)
        print(f'{math.degrees(t3):4.0f} {math.degrees(g):4.0f} {res.outcome:>8} '
              f'{opening:8.2f} {force:6.0f} {driven:7.0f} {force / max(driven, 1e-9):5.2f} '
              f'{predicted:6.0f} {no_turn:7.0f} {",".join(touched) or "-":>10}'
              f'  {res.reason[:70]}', flush=True)


if __name__ == '__main__':
    main()
