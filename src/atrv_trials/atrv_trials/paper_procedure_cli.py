"""`door_trials sweep --procedure paper`: the paper's procedure on the MuJoCo world, no ROS stack
(atrv_trials.paper_procedure)."""

from __future__ import annotations

import math
import shlex
import sys
import time

from atrv_common.config_files import config_file

PROCEDURES = ('stack', 'paper')


def add_paper_procedure_arguments(parser) -> None:
    parser.add_argument('--procedure', choices=PROCEDURES, default='stack',
                        help="stack: door_opener's trials on the full simulated stack; paper: "
                             "the paper's procedure (magnet on, pins out, a slow straight "
                             'drive until the grasp lets go) on the MuJoCo world, every object')
    parser.add_argument('--speed-mps', type=float, default=None,
                        help='--procedure paper: drive speed (default 0.02, the paper\'s)')
    parser.add_argument('--check-speed-mps', type=float, default=None,
                        help='--procedure paper: run every pose again at this speed and say '
                             'how much the achieved openings differ (the dynamics\' share)')


def _command(args, speed: float) -> str:
    """The command line that regenerates the table (without where it is written)."""
    words = ['door_trials', 'sweep', '--procedure', 'paper']
    if args.door:
        words += ['--door', args.door]
    words += ['--speed-mps', f'{speed:g}']
    if args.check_speed_mps:
        words += ['--check-speed-mps', f'{args.check_speed_mps:g}']
    return ' '.join(shlex.quote(w) for w in words)


def _progress(case) -> None:
    from atrv_trials.paper_procedure import _scale

    scale, unit = _scale(case.kind)
    where = f'{case.object_name} {math.degrees(case.theta3_0_rad):3.0f}/' \
            f'{math.degrees(case.gamma_rad):3.0f}'
    if case.not_run:
        print(f'[paper] {where}: not run: {case.not_run}', flush=True)
        return
    print(f'[paper] {where}: predicted {case.predicted * scale:7.2f} achieved '
          f'{case.achieved * scale:7.2f} {unit} ({case.end}, {case.travel_m:.3f} m, '
          f'{case.peak_force_n:.0f} N){" " + " ".join(case.contacts) if case.contacts else ""}',
          flush=True)


def _speed_check(results, others, speed: float, other_speed: float) -> str:
    from atrv_trials.paper_procedure import _scale

    parts = []
    for name, cases in results.items():
        scale, unit = _scale(cases[0].kind)
        diffs = [abs(a.achieved - b.achieved) * scale for a, b in zip(cases, others[name])
                 if a.achieved is not None and b.achieved is not None
                 and not a.collided and not b.collided]
        if diffs:
            parts.append(f'{name} {max(diffs):.2f} {unit}')
    return (f'- speed check: at {other_speed:g} m/s instead of {speed:g} m/s the achieved '
            f'openings of the collision-free poses differ by at most: {", ".join(parts)}')


def cmd_sweep_paper(args) -> int:
    from atrv_common.profiles import load_objects, load_robot_geometry
    from atrv_trials.paper_procedure import (
        PAPER_OBJECTS,
        PAPER_SPEED_MPS,
        paper_markdown,
        run_object,
    )
    from door_opening_behavior.hinge import hinge_mirror
    from door_opening_behavior.planner import PAPER_ANGLES_RAD

    speed = args.speed_mps or PAPER_SPEED_MPS
    objects = load_objects(config_file('doors.yaml'))
    names = [args.door] if args.door else list(PAPER_OBJECTS)
    unknown = [n for n in names if n not in objects]
    if unknown:
        print(f'unknown object {unknown[0]!r}; known: {", ".join(objects)}', file=sys.stderr)
        return 2
    robot = load_robot_geometry(config_file('robot.yaml'))
    t0 = time.monotonic()

    def run_all(at_speed: float, progress):
        out = {}
        for name in names:
            mirror = hinge_mirror(objects[name])
            angles = [mirror.angle(a) for a in PAPER_ANGLES_RAD]
            out[name] = run_object(robot, objects[name], angles, speed_mps=at_speed,
                                   progress=progress)
        return out

    results = run_all(speed, _progress)
    check = ''
    if args.check_speed_mps:
        print(f'[paper] the same at {args.check_speed_mps:g} m/s', flush=True)
        check = _speed_check(results, run_all(args.check_speed_mps, None), speed,
                             args.check_speed_mps)
    table = paper_markdown(results, command=_command(args, speed), speed_mps=speed,
                           speed_check=check)
    if args.table:
        args.table.parent.mkdir(parents=True, exist_ok=True)
        args.table.write_text(table)
    print('\n' + table)
    print(f'({time.monotonic() - t0:.0f} s)')
    return 0
