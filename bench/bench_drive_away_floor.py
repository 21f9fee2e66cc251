#!/usr/bin/env python3
"""Why the drive-away cannot reach a door's success opening faster: the planner's start poses
by predicted time (the sequencer's drive rule, door_estimator.drive_time_s, at door_opener's
speed and acceleration), and what rules each faster pose out.

For every start pose of the grid (theta3(0), gamma at 1 deg over [0, 90] deg, or wider with
--range-deg) predicted to pass the success opening within --goal-s, it counts those whose
swept base stays clear of the wall, those whose leaf (the profile's leaf_width_m) stays clear
of the base rectangle until the base stops, and until it passes the target, and the approach's
turn-in-place rule; for the fastest poses ruled out by the leaf alone it prints where the leaf
first meets the base. Kinematics only, no processes.

    python bench/bench_drive_away_floor.py [--door human] [--goal-s 1.23] [--range-deg 0 90]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from atrv_common.profiles import load_object
from door_opening_behavior import planner
from door_opening_behavior.door_estimator import (
    _in_front_of_wall,
    approachable,
    choose_start,
    drive_time_s,
)
from door_opening_behavior.kinematics import load_robot, model_for

ROOT = Path(__file__).resolve().parents[1]


def first_leaf_contact_m(model, robot, t3: float, g: float, stop_m: float,
                         leaf_m: float) -> float | None:
    """The least travel (to 5 mm) at which the leaf crosses the base rectangle, or None."""
    one = (np.array([t3]), np.array([g]))
    if not planner.door_sweep_hits_base(model, robot, *one, np.array([stop_m]), leaf_m)[0]:
        return None
    for s in np.arange(0.005, stop_m + 0.005, 0.005):
        if planner.door_sweep_hits_base(model, robot, *one, np.array([s]), leaf_m,
                                        samples=2)[0]:
            return float(s)
    return stop_m


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--door', default='human')
    ap.add_argument('--speed', type=float, default=1.0)
    ap.add_argument('--accel', type=float, default=1.0)
    ap.add_argument('--goal-s', type=float, default=1.23,
                    help='predicted drive time to success (1.3 s less the ~0.07 s the '
                         'simulated base lags the commanded ramp)')
    ap.add_argument('--range-deg', type=float, nargs=2, default=(0.0, 90.0))
    ap.add_argument('--show', type=int, default=8)
    args = ap.parse_args()
    profile = load_object(args.door, ROOT / 'config' / 'doors.yaml')
    robot = load_robot(ROOT / 'config' / 'robot.yaml')
    model = model_for(profile, robot.arm)
    leaf = profile.leaf_width_m
    pick = choose_start(model, robot, None, None, args.speed, args.accel, leaf_width_m=leaf)
    print(f'{args.door}: {args.speed} m/s, {args.accel} m/s^2; the planner picks theta3(0) '
          f'{math.degrees(pick.theta3_0_rad):.0f} deg, gamma {math.degrees(pick.gamma_rad):.0f} '
          f'deg, predicted {pick.predicted_time_s:.2f} s ({pick.how})')
    lo, hi = (math.radians(v) for v in args.range_deg)
    smap = planner.success_map(model, math.radians(1.0), (lo, hi), (lo, hi))
    res = smap.result
    tt, gg = np.meshgrid(smap.theta3_rad, smap.gamma_rad, indexing='ij')
    times, stop = drive_time_s(np.where(res.success, res.success_travel_m, np.nan),
                               res.travel_m - 0.03, args.speed, args.accel, with_stop=True)
    times, stop = times.reshape(tt.shape), stop.reshape(tt.shape)
    fast = np.isfinite(times) & (times <= args.goal_s)
    t3, g, s_stop = tt[fast], gg[fast], stop[fast]
    s_success = res.success_travel_m[fast]
    wall0 = planner.swept_footprint_fits(model, robot, t3, g, s_stop, _in_front_of_wall(0.0))
    wall5 = planner.swept_footprint_fits(model, robot, t3, g, s_stop, _in_front_of_wall(0.05))
    leaf_stop = ~planner.door_sweep_hits_base(model, robot, t3, g, s_stop, leaf)
    leaf_success = ~planner.door_sweep_hits_base(model, robot, t3, g, s_success, leaf)
    turn = approachable(model, robot, t3, g)
    print(f'start poses predicted at <= {args.goal_s:.2f} s: {int(fast.sum())} '
          f'(of {tt.size}, theta3(0) and gamma in {args.range_deg[0]:.0f}..'
          f'{args.range_deg[1]:.0f} deg)')
    for label, ok in (('base swept clear of the wall (0 cm)', wall0),
                      ('  and 5 cm (the planner\'s rule)', wall5),
                      ('leaf clear of the base until it stops', leaf_stop),
                      ('leaf clear of the base until the target', leaf_success),
                      ('room to turn onto the grasp line', turn),
                      ('wall (0 cm) and leaf to the target', wall0 & leaf_success),
                      ('all of the planner\'s rules', wall5 & leaf_stop & turn)):
        print(f'  {label:42} {int(ok.sum()):5d}')
    order = np.argsort(times[fast], kind='stable')
    shown = 0
    print('the fastest of them clear of the wall, where the leaf first meets the base:')
    for k in order:
        if not wall0[k] or shown >= args.show:
            continue
        shown += 1
        first = first_leaf_contact_m(model, robot, float(t3[k]), float(g[k]),
                                     float(s_stop[k]), leaf)
        where = 'never' if first is None else f'after {first:.3f} m'
        print(f'  theta3(0) {math.degrees(t3[k]):3.0f} gamma {math.degrees(g[k]):3.0f}: '
              f'{times[fast][k]:.2f} s, {s_success[k]:.3f} m to the target, leaf {where}')


if __name__ == '__main__':
    main()
