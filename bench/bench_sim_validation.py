#!/usr/bin/env python3
"""The paper's Section IV.B on the MuJoCo world: 16 start poses x {cabinet, human, cage}.

For each (theta3(0), gamma): the kinematic prediction (door_opening_behavior.kinematics), the
simulated maximum opening while attached (clutches open, base driven straight and slowly), the
deviation, and collisions. Prints one table per door and the max / std of the deviations over
the cases without a robot-door collision, next to the paper's Table 2 (5.5 / 4.2 / 1.6 deg).

    python bench/bench_sim_validation.py [--speed 0.02] [--objects cabinet human cage]
        [--drive plant|rflex] [--rate 5]

--drive rflex commands the base as the bridge would: rFLEX packets over the SimRig's pty, the
world paced by its RealTimeLoop at --rate x real time (slower: use --speed 0.05 or so).
"""

import argparse
import math
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from atrv_common.profiles import load_object, load_robot_geometry  # noqa: E402
from atrv_sim.world import World  # noqa: E402
from atrv_trials.sim_validation import (  # noqa: E402
    PAPER_SIM_DEVIATION_DEG,
    straight_pull,
    straight_pull_rflex,
)
from door_opening_behavior.kinematics import load_robot, model_for  # noqa: E402

GRID_DEG = (0, 30, 60, 90)


def run(name: str, speed: float, drive: str = 'plant',
        rate: float = 5.0) -> tuple[list[float], int]:
    robot = load_robot_geometry(ROOT / 'config' / 'robot.yaml')
    obj = load_object(name, ROOT / 'config' / 'doors.yaml')
    model = model_for(obj, load_robot(ROOT / 'config' / 'robot.yaml').arm)
    world = World(robot, obj)
    print(f'\n## {name} (d = {obj.radius_m} m), drive {speed} m/s through the {drive}'
          + (f' at {rate}x real time' if drive == 'rflex' else ''))
    print(f"{'th3':>4} {'gam':>4} {'predicted':>10} {'limit':>14} {'sim':>7} {'dev':>6} "
          f"{'+momentum':>9} {'end':>15}  collisions")
    deviations, collided = [], 0
    for t3 in GRID_DEG:
        for g in GRID_DEG:
            th3, gam = math.radians(t3), math.radians(g)
            pred = model.predict_straight(th3, gam)
            if drive == 'rflex':
                res = straight_pull_rflex(robot, obj, th3, gam, speed_mps=speed, rate=rate,
                                          wall_timeout_s=600.0)
            else:
                res = straight_pull(robot, obj, th3, gam, speed_mps=speed, world=world)
            dev = math.degrees(res.max_opening_attached - pred.max_opening)
            hit = res.door_collision or res.start_collision
            cols = ' '.join(f'{a}-{b}' for a, b in sorted(res.collisions)) or '-'
            if hit:
                collided += 1
            else:
                deviations.append(dev)
            print(f'{t3:4d} {g:4d} {math.degrees(pred.max_opening):10.1f} {pred.limit:>14} '
                  f'{math.degrees(res.max_opening_attached):7.1f} '
                  f"{(f'{dev:6.1f}' if not hit else '     *')} "
                  f'{math.degrees(res.max_opening):9.1f} {res.end_reason:>15}  {cols}',
                  flush=True)
    return deviations, collided


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--speed', type=float, default=0.02, help='drive speed m/s (paper: 0.02)')
    ap.add_argument('--objects', nargs='+', default=['cabinet', 'human', 'cage'])
    ap.add_argument('--drive', choices=('plant', 'rflex'), default='plant',
                    help='base commanded by its plant, or over the rFLEX pty like the bridge')
    ap.add_argument('--rate', type=float, default=5.0, help='--drive rflex: x real time')
    args = ap.parse_args()
    summary = []
    t0 = time.monotonic()
    for name in args.objects:
        devs, collided = run(name, args.speed, args.drive, args.rate)
        summary.append((name, devs, collided))
    print('\n## deviation sim - kinematics over cases without robot-door collision (deg)')
    print(f"{'object':>8} {'n':>3} {'coll':>4} {'max|dev|':>9} {'std':>6} {'paper max':>10} "
          f"{'paper std':>10}")
    for name, devs, collided in summary:
        worst = max((abs(d) for d in devs), default=float('nan'))
        std = statistics.pstdev(devs) if len(devs) > 1 else float('nan')
        pmax, pstd = PAPER_SIM_DEVIATION_DEG.get(name, (float('nan'), float('nan')))
        print(f'{name:>8} {len(devs):3d} {collided:4d} {worst:9.2f} {std:6.2f} {pmax:10.1f} '
              f'{pstd:10.1f}')
    print(f'(wall time {time.monotonic() - t0:.0f} s; * = robot-door collision, excluded)')


if __name__ == '__main__':
    main()
