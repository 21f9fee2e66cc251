#!/usr/bin/env python3
"""The best any corrected drive can do from a start pose: a search over all heading sequences.

The corrector chooses greedily, one re-planning step at a time. This searches every sequence
of turns instead (2 cm steps, `--turns` turn choices per step within the curvature limit, the
base turning about base_link with the arm mount behind it, as `corrected_drive` models it),
keeping every distinct platform state (5 mm, 0.01 rad) of each step, under the reach margin
and the wall clearance (not the leaf, not the braking room: an upper bound). Prints, per pose
and curvature, the largest opening reached with no reach margin and, if that reaches the
success opening, the largest reach margin that still does.

    python bench/bench_course_reach.py [--door human] [--poses 0/0 0/30] [--curvature 2 4]

A few minutes per pose at the higher curvatures.
"""

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_straight_stop import reachable_poses  # noqa: E402

from atrv_common.profiles import load_object  # noqa: E402
from door_opening_behavior.door_estimator import COURSE_WALL_CLEARANCE_M  # noqa: E402
from door_opening_behavior.kinematics import load_robot, model_for  # noqa: E402

STEP_M = 0.02
CELL = (0.005, 0.01)          # m, rad: states closer than this count as one


def best_opening(model, robot, theta3, gamma, curvature, margin_m, turns, max_travel_m=4.0):
    """The largest opening (rad) any heading sequence reaches, stopping at the success angle."""
    x0, y0, _ = model.start_pose(theta3, gamma)
    sigma = math.copysign(1.0, math.cos(theta3 - model.beta_rad))
    states = np.array([[x0, y0, gamma]])
    deltas = np.linspace(-curvature * STEP_M, curvature * STEP_M, turns)[None, :]
    mx, best = robot.mount_x_m, 0.0
    for _ in range(int(max_travel_m / STEP_M)):
        h0 = states[:, 2:3]
        h = h0 + deltas
        a, b = mx * (np.cos(deltas) - 1.0), mx * np.sin(deltas)      # the mount's swing
        x = (states[:, 0:1] - a * np.sin(h0) - b * np.cos(h0) - STEP_M * np.sin(h)).ravel()
        y = (states[:, 1:2] + a * np.cos(h0) - b * np.sin(h0) + STEP_M * np.cos(h)).ravel()
        h = h.ravel()
        r2 = np.hypot(x, y)
        cos_alpha = (model.r1_m ** 2 + r2 ** 2 - model.arm.arm_m ** 2) / (2 * model.r1_m * r2)
        opening = (np.arctan2(y, x) - model.beta_rad
                   - sigma * np.arccos(np.clip(cos_alpha, -1.0, 1.0)))
        ok = (np.minimum(model.outer_m - r2, r2 - model.inner_m) >= margin_m) & (opening >= 0.0)
        ok &= robot.footprint(x, y, h)[..., 1].min(axis=-1) >= COURSE_WALL_CLEARANCE_M
        if not ok.any():
            break
        x, y, h, opening = x[ok], y[ok], h[ok], opening[ok]
        key = np.stack([np.round(x / CELL[0]), np.round(y / CELL[0]), np.round(h / CELL[1])], 1)
        _, keep = np.unique(key, axis=0, return_index=True)
        states = np.stack([x[keep], y[keep], h[keep]], 1)
        best = max(best, float(opening[keep].max()))
        if best >= model.success_rad:
            break
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--door', default='human')
    ap.add_argument('--poses', nargs='*', default=None, help='e.g. 0/0 30/0')
    ap.add_argument('--curvature', nargs='*', type=float, default=[2.0, 3.0, 4.0])
    ap.add_argument('--turns', type=int, default=9)
    args = ap.parse_args()
    robot = load_robot(ROOT / 'config' / 'robot.yaml')
    model = model_for(load_object(args.door, ROOT / 'config' / 'doors.yaml'), robot.arm)
    print(f'{args.door}: success at {math.degrees(model.success_rad):.1f} deg; per curvature '
          '(1/m): largest opening with no reach margin, and the largest margin reaching success')
    print(f"{'th3':>4} {'gam':>4}  " + '  '.join(f'{c:>16.0f}' for c in args.curvature))
    for t3, g in reachable_poses(model, robot, args.poses):
        cells = []
        for c in args.curvature:
            top = best_opening(model, robot, t3, g, c, 0.0, args.turns)
            if top < model.success_rad:
                cells.append(f'{math.degrees(top):5.1f} deg, none')
                continue
            lo, hi = 0.0, 0.1
            for _ in range(5):
                mid = 0.5 * (lo + hi)
                if best_opening(model, robot, t3, g, c, mid, args.turns) >= model.success_rad:
                    lo = mid
                else:
                    hi = mid
            cells.append(f'ok, <= {100 * lo:4.1f} cm')
        print(f'{math.degrees(t3):4.0f} {math.degrees(g):4.0f}  '
              + '  '.join(f'{c:>16}' for c in cells), flush=True)


if __name__ == '__main__':
    main()
