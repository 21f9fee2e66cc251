"""door_trials predict / map / plan / correct: the kinematics at the command line.

Degrees at this edge only; everything inside is SI. Objects come from config/doors.yaml
(--door NAME) or the command line (--radius for a door, --travel for a drawer, --knob). For a
left-hinged door the angles in and out are its own frame's (theta3 and gamma negative where the
right-hinged door's are positive); the kinematics run on the mirror image (hinge.py).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from atrv_common.profiles import DOOR, DRAWER, load_objects
from door_opening_behavior import kinematics as K
from door_opening_behavior import planner as P
from door_opening_behavior.hinge import RIGHT, HingeMirror, hinge_mirror


def _add_object_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--door', metavar='NAME',
                        help='object profile of doors.yaml (cabinet, human, cage, drawer)')
    parser.add_argument('--radius', type=float, metavar='M',
                        help='custom door: hinge-to-handle radius d in metres (knob and '
                        'clearance from --door, or the first door of doors.yaml)')
    parser.add_argument('--travel', type=float, metavar='M',
                        help='custom drawer: slide travel in metres (knob and success fraction '
                        'from --door, or the first drawer of doors.yaml)')
    parser.add_argument('--knob', type=float, metavar='M', help='knob length k in metres')
    parser.add_argument('--doors-file', metavar='YAML', help='doors.yaml to read')
    parser.add_argument('--robot-file', metavar='YAML', help='robot.yaml to read')


def _finite_positive(value: float | None, name: str) -> None:
    if value is not None and not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be a positive number, got {value}')


def resolve_object(args: argparse.Namespace) -> tuple[str, K.DoorModel | K.DrawerModel,
                                                      K.RobotProfile]:
    """The model named or described by the arguments, and the robot."""
    robot = K.load_robot(args.robot_file)
    _finite_positive(args.radius, '--radius')
    _finite_positive(args.travel, '--travel')
    if args.knob is not None and not (math.isfinite(args.knob) and args.knob >= 0.0):
        raise ValueError(f'--knob must be >= 0, got {args.knob}')
    if args.radius is not None and args.travel is not None:
        raise ValueError('give --radius (door) or --travel (drawer), not both')
    if args.door is None and args.radius is None and args.travel is None:
        raise ValueError('name an object with --door NAME, or a custom one with --radius/--travel')
    objects = load_objects(args.doors_file)
    base = None
    if args.door is not None:
        if args.door not in objects:
            raise ValueError(f'unknown object {args.door!r}; known: {", ".join(objects)}')
        base = objects[args.door]
    name = args.door or 'custom'
    kind = DOOR if args.radius is not None else DRAWER if args.travel is not None else base.kind
    named = base if base is not None and base.kind == kind else None
    # What a custom object does not give comes from the first profile of its kind.
    like = named or next((o for o in objects.values() if o.kind == kind), None)
    if like is None:
        raise ValueError(f'doors.yaml has no {kind} profile to take the other fields from')
    knob = args.knob if args.knob is not None else like.knob_m
    if kind == DOOR:
        radius = args.radius if args.radius is not None else like.radius_m
        if named is not None and named.success_criterion == 'angle':
            success = named.success_angle_rad
        else:
            success = K.door_success_angle(radius, like.success_clearance_m)
        stop = named.stop_angle_rad if named is not None else math.pi
        return name, K.DoorModel(radius, knob, robot.arm, success, stop_angle_rad=stop), robot
    travel = args.travel if args.travel is not None else like.travel_m
    return name, K.DrawerModel(travel, knob, robot.arm,
                               like.success_travel_fraction * travel), robot


def resolve_mirror(args: argparse.Namespace) -> HingeMirror:
    """The named profile's hinge side (a custom door from --radius alone is right-hinged)."""
    if args.door is None:
        return RIGHT
    return hinge_mirror(K.load_objects(args.doors_file)[args.door])


def _mirrored_map(smap: P.SuccessMap, mirror: HingeMirror) -> P.SuccessMap:
    """A success map over the door's own angles (theta3, gamma negated for a left hinge)."""
    if not mirror.left:
        return smap
    res = dataclasses.replace(smap.result, theta3_0_rad=mirror.angle(smap.result.theta3_0_rad),
                              gamma_rad=mirror.angle(smap.result.gamma_rad))
    return dataclasses.replace(smap, theta3_rad=mirror.angle(smap.theta3_rad),
                               gamma_rad=mirror.angle(smap.gamma_rad), result=res)


def _opening_key(model) -> str:
    return 'max_opening_deg' if model.kind == 'door' else 'max_opening_m'


def _opening_value(model, value: float) -> float:
    return round(math.degrees(value), 4) if model.kind == 'door' else round(value, 5)


def _num(value: float, digits: int = 5) -> float | None:
    return round(float(value), digits) if math.isfinite(value) else None


def _header(name: str, model, mirror: HingeMirror) -> dict[str, Any]:
    out: dict[str, Any] = {'door': name, 'kind': model.kind,
                           'radius_m': model.radius_m if model.kind == 'door' else None,
                           'knob_m': model.knob_m}
    if model.kind == 'door':
        out['hinge_side'] = 'left' if mirror.left else 'right'
        out['success_threshold_deg'] = round(math.degrees(model.success_rad), 4)
    else:
        out['travel_m'] = model.travel_m
        out['success_threshold_m'] = model.success_m
    return out


def _case(model, t3: float, g: float, max_opening: float, success: bool, limit: str,
          travel: float, success_travel: float) -> dict[str, Any]:
    return {'theta3_deg': round(math.degrees(t3), 6), 'gamma_deg': round(math.degrees(g), 6),
            _opening_key(model): _opening_value(model, max_opening), 'success': bool(success),
            'limit': limit, 'travel_m': _num(travel), 'success_travel_m': _num(success_travel)}


def _format_opening(model, value: float) -> str:
    return f'{math.degrees(value):7.2f} deg' if model.kind == 'door' else f'{value:7.4f} m'


def _add_collisions(cases, model, robot, leaf, t3, g, travel) -> None:
    """Doors: flag start poses whose door leaf sweeps through the base (the paper's tyre
    interference): the kinematics ignores it, the simulation does not."""
    if model.kind != 'door':
        return
    hits = P.door_sweep_hits_base(model, robot, t3, g, travel, leaf)
    for case, hit in zip(cases, np.atleast_1d(hits)):
        case['door_hits_base'] = bool(hit)


def _leaf_width(args: argparse.Namespace, model) -> float | None:
    if model.kind != 'door' or args.door is None or args.radius is not None:
        return None
    return load_objects(args.doors_file)[args.door].leaf_width_m


def cmd_predict(args: argparse.Namespace) -> int:
    name, model, robot = resolve_object(args)
    mirror = resolve_mirror(args)
    robot = mirror.robot(robot)
    leaf = _leaf_width(args, model)
    if args.grid is not None:
        step = math.radians(args.grid)
        angles = P.grid(step)
        tt, gg = np.meshgrid(angles, angles, indexing='ij')
        arr = model.straight_arrays(tt.ravel(), gg.ravel())
        limits = arr.limits()
        cases = [_case(model, mirror.angle(tt.ravel()[i]), mirror.angle(gg.ravel()[i]),
                       arr.max_opening[i], arr.success[i], limits[i], arr.travel_m[i],
                       arr.success_travel_m[i])
                 for i in range(tt.size)]
        _add_collisions(cases, model, robot, leaf, tt.ravel(), gg.ravel(), arr.travel_m)
    else:
        if args.theta3 is None or args.gamma is None:
            raise ValueError('give --theta3 DEG and --gamma DEG, or --grid STEP')
        for label, value in (('--theta3', args.theta3), ('--gamma', args.gamma)):
            if not math.isfinite(value):
                raise ValueError(f'{label} must be finite, got {value}')
        pred = model.predict_straight(mirror.angle(math.radians(args.theta3)),
                                      mirror.angle(math.radians(args.gamma)))
        cases = [_case(model, mirror.angle(pred.theta3_0_rad), mirror.angle(pred.gamma_rad),
                       pred.max_opening, pred.success, pred.limit, pred.travel_m,
                       pred.success_travel_m)]
        _add_collisions(cases, model, robot, leaf, np.array([pred.theta3_0_rad]),
                        np.array([pred.gamma_rad]), np.array([pred.travel_m]))
    if args.json:
        print(json.dumps({**_header(name, model, mirror), 'cases': cases}, indent=1))
        return 0
    key = _opening_key(model)
    print(f'{name}: {model!r}' + (', hinged on the left (angles mirrored)' if mirror.left
                                  else ''))
    print(f'{"theta3":>7} {"gamma":>7} {"max opening":>13} {"success":>7} {"travel":>8} limit')
    for c in cases:
        value = c[key]
        shown = f'{value:9.2f} deg' if model.kind == 'door' else f'{value:11.4f} m'
        print(f'{c["theta3_deg"]:7.1f} {c["gamma_deg"]:7.1f} {shown:>13} '
              f'{"yes" if c["success"] else "no":>7} {c["travel_m"] or 0.0:8.3f} {c["limit"]}')
    return 0


def write_map_csv(path: Path, model, smap: P.SuccessMap) -> None:
    res = smap.result
    limits = res.limits()
    key = _opening_key(model)
    with open(path, 'w', newline='', encoding='utf-8') as fh:
        writer = csv.writer(fh)
        header = ['theta3_deg', 'gamma_deg', key, 'success', 'limit', 'travel_m',
                  'success_travel_m']
        if smap.fits is not None:
            header.append('fits_free_space')
        writer.writerow(header)
        for i, t3 in enumerate(smap.theta3_rad):
            for j, g in enumerate(smap.gamma_rad):
                row = [round(math.degrees(t3), 6), round(math.degrees(g), 6),
                       _opening_value(model, res.max_opening[i, j]), int(res.success[i, j]),
                       limits[i, j], _num(res.travel_m[i, j]), _num(res.success_travel_m[i, j])]
                if smap.fits is not None:
                    row.append(int(smap.fits[i, j]))
                writer.writerow(row)


def _free_space(args: argparse.Namespace) -> np.ndarray | None:
    if getattr(args, 'corridor', None) is not None and getattr(args, 'free_space', None):
        raise ValueError('give --corridor or --free-space, not both')
    if getattr(args, 'corridor', None) is not None:
        return P.corridor(args.corridor)
    if getattr(args, 'free_space', None):
        return P.parse_polygon(args.free_space)
    return None


def cmd_map(args: argparse.Namespace) -> int:
    from atrv_trials import plots  # matplotlib only when plotting

    name, model, robot = resolve_object(args)
    mirror = resolve_mirror(args)
    if not (math.isfinite(args.step) and args.step > 0):
        raise ValueError(f'--step must be positive, got {args.step}')
    free = mirror.polygon(_free_space(args))
    smap = _mirrored_map(P.success_map(model, math.radians(args.step), free_space=free,
                                       robot=mirror.robot(robot)), mirror)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    plots.plot_success_map(smap, model, name, out)
    csv_path = Path(args.csv) if args.csv else out.with_suffix('.csv')
    write_map_csv(csv_path, model, smap)
    written = [out, csv_path]
    if args.curves:
        stem = out.with_suffix('')
        for family, path in (('theta3', Path(f'{stem}_vs_theta3.png')),
                             ('gamma', Path(f'{stem}_vs_gamma.png'))):
            plots.plot_curves(model, name, family, path, angle_sign=mirror.sign)
            written.append(path)
    count = int(np.count_nonzero(smap.feasible))
    print(f'{name}: {count} of {smap.feasible.size} start poses succeed; wrote '
          + ', '.join(str(p) for p in written))
    return 0


def cmd_plan_as_door_opener(args: argparse.Namespace) -> int:
    """The pose door_opener itself picks (door_estimator.choose_start: braking-aware time to
    success, wall and leaf clearance), which the paper-objective planner can differ from."""
    from door_opening_behavior.door_estimator import choose_start

    name, model, robot = resolve_object(args)
    mirror = resolve_mirror(args)
    for value, flag in ((args.speed, '--speed'), (args.accel, '--accel')):
        _finite_positive(value, flag)
    choice = choose_start(model, mirror.robot(robot), None, None, args.speed, args.accel,
                          leaf_width_m=_leaf_width(args, model), step_rad=math.radians(args.step))
    pred = model.predict_straight(choice.theta3_0_rad, choice.gamma_rad)
    out = {**_header(name, model, mirror), 'objective': 'door_opener', 'found': True,
           'theta3_deg': round(math.degrees(mirror.angle(choice.theta3_0_rad)), 4),
           'gamma_deg': round(math.degrees(mirror.angle(choice.gamma_rad)), 4),
           _opening_key(model): _opening_value(model, pred.max_opening),
           'success': pred.success, 'limit': pred.limit,
           'predicted_time_s': _num(choice.predicted_time_s, 3), 'how': choice.how,
           'speed_mps': choice.speed_mps, 'accel_mps2': args.accel}
    _print_plan(args, out, f'{name} (as door_opener picks at {args.speed} m/s, {args.accel} '
                           'm/s^2)', _format_opening(model, pred.max_opening), pred,
                f'; {choice.how}, predicted {choice.predicted_time_s:.2f} s at '
                f'{choice.speed_mps:.2f} m/s')
    return 0


def _print_plan(args: argparse.Namespace, out: dict, head: str, opening: str, pred,
                tail: str) -> None:
    """A chosen start pose: the JSON document, or one line for a person."""
    if args.json:
        print(json.dumps(out, indent=1))
        return
    print(f'{head}: theta3(0) = {out["theta3_deg"]:.1f} deg, gamma = {out["gamma_deg"]:.1f} '
          f'deg -> {opening} ({pred.limit}), success {"yes" if pred.success else "no"}{tail}')


def cmd_plan(args: argparse.Namespace) -> int:
    if args.as_door_opener:
        return cmd_plan_as_door_opener(args)
    name, model, robot = resolve_object(args)
    mirror = resolve_mirror(args)
    free = mirror.polygon(_free_space(args))
    margin = None
    if args.margin is not None:
        if not math.isfinite(args.margin) or args.margin < 0:
            raise ValueError(f'--margin must be >= 0, got {args.margin}')
        margin = math.radians(args.margin) if model.kind == 'door' else args.margin
    leaf = _leaf_width(args, model)
    result = P.plan(model, args.objective, math.radians(args.step), free_space=free,
                    robot=mirror.robot(robot), avoid_door_hits=not args.allow_door_hits,
                    leaf_width_m=leaf, margin=margin)
    if result is None:
        msg = {'door': name, 'objective': args.objective, 'found': False,
               'reason': 'no start pose keeps the base inside the free space'}
        print(json.dumps(msg) if args.json else f'{name}: {msg["reason"]}')
        return 1
    pred = result.prediction
    time_s = P.drive_time_s(result.drive_m, args.speed, args.accel)
    out = {**_header(name, model, mirror), 'objective': result.objective, 'found': True,
           'theta3_deg': round(math.degrees(mirror.angle(result.theta3_0_rad)), 4),
           'gamma_deg': round(math.degrees(mirror.angle(result.gamma_rad)), 4),
           _opening_key(model): _opening_value(model, pred.max_opening),
           'success': pred.success, 'limit': pred.limit, 'travel_m': _num(pred.travel_m),
           'success_travel_m': _num(pred.success_travel_m), 'drive_m': _num(result.drive_m),
           'drive_time_s': _num(time_s, 3), 'speed_mps': args.speed, 'accel_mps2': args.accel,
           'candidates': result.candidates, 'feasible': result.feasible}
    if args.corrected:
        from door_opening_behavior import corrected as C
        cor = C.corrected_drive(model, result.theta3_0_rad, result.gamma_rad)
        out['corrected'] = {_opening_key(model): _opening_value(model, cor.max_opening),
                            'success': cor.success, 'limit': cor.limit,
                            'travel_m': _num(cor.travel_m)}
    _print_plan(args, out, f'{name} ({args.objective})', _format_opening(model, pred.max_opening),
                pred, f', drive {result.drive_m:.3f} m (~{time_s:.2f} s at {args.speed} m/s, '
                f'{args.accel} m/s^2); {result.feasible} of {result.candidates} poses succeed')
    return 0


def cmd_correct(args: argparse.Namespace) -> int:
    from door_opening_behavior import corrected as C

    name, model, _ = resolve_object(args)
    mirror = resolve_mirror(args)
    rows = C.compare_paper_poses(model)

    def deg(angle_rad: float) -> float:
        return math.degrees(mirror.angle(angle_rad))
    if args.plot_dir:
        from atrv_trials import plots

        out_dir = Path(args.plot_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        for r in rows:
            plots.plot_corrected_path(
                model, r.corrected, name,
                out_dir / f'{name}_t3_{deg(r.theta3_0_rad):.0f}_g_{deg(r.gamma_rad):.0f}.png',
                straight_travel_m=r.straight.travel_m, angle_sign=mirror.sign)
    if args.json:
        print(json.dumps({**_header(name, model, mirror), 'cases': [
            {'theta3_deg': round(deg(r.theta3_0_rad), 4),
             'gamma_deg': round(deg(r.gamma_rad), 4),
             'straight': {_opening_key(model): _opening_value(model, r.straight.max_opening),
                          'success': r.straight.success, 'limit': r.straight.limit},
             'corrected': {_opening_key(model): _opening_value(model, r.corrected.max_opening),
                           'success': r.corrected.success, 'limit': r.corrected.limit,
                           'travel_m': _num(r.corrected.travel_m)}} for r in rows],
            'straight_successes': sum(r.straight.success for r in rows),
            'corrected_successes': sum(r.corrected.success for r in rows)}, indent=1))
        return 0
    print(f'{name}: straight vs course-corrected drive from the paper\'s 16 start poses')
    print(f'{"theta3":>7} {"gamma":>7} {"straight":>14} {"corrected":>14}  corrected limit')
    for r in rows:
        print(f'{deg(r.theta3_0_rad):7.0f} {deg(r.gamma_rad):7.0f} '
              f'{_format_opening(model, r.straight.max_opening):>11}'
              f'{"*" if r.straight.success else " ":>3}'
              f'{_format_opening(model, r.corrected.max_opening):>11}'
              f'{"*" if r.corrected.success else " ":>3}  {r.corrected.limit}')
    print(f'successes (*): straight {sum(r.straight.success for r in rows)}/16, corrected '
          f'{sum(r.corrected.success for r in rows)}/16')
    return 0


def _guard(func):
    def run(args: argparse.Namespace) -> int:
        try:
            return func(args)
        except (ValueError, KeyError, OSError) as exc:
            print(f'door_trials {args.command}: error: {exc}', file=sys.stderr)
            return 2
    return run


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser('predict', help='predict the straight-drive opening')
    _add_object_args(p)
    p.add_argument('--theta3', type=float, metavar='DEG', help='initial theta3 in degrees')
    p.add_argument('--gamma', type=float, metavar='DEG', help='path angle gamma in degrees')
    p.add_argument('--grid', type=float, metavar='STEP',
                   help='every theta3, gamma in 0..90 deg at STEP degrees')
    p.add_argument('--json', action='store_true', help='print JSON')
    p.set_defaults(func=_guard(cmd_predict))

    m = subparsers.add_parser('map', help='success map (PNG + CSV) like the paper\'s Fig. 5')
    _add_object_args(m)
    m.add_argument('--out', required=True, metavar='FILE.png')
    m.add_argument('--csv', metavar='FILE.csv', help='default: the PNG path with .csv')
    m.add_argument('--step', type=float, default=1.0, metavar='DEG', help='grid step (1 deg)')
    m.add_argument('--curves', action='store_true',
                   help='also write the Figs. 3-4 curve families (<out>_vs_theta3/gamma.png)')
    _add_free_space_args(m)
    m.set_defaults(func=_guard(cmd_map))

    q = subparsers.add_parser('plan', help='pick theta3(0) and gamma for an objective')
    _add_object_args(q)
    q.add_argument('--objective', choices=P.OBJECTIVES, default='opening')
    q.add_argument('--step', type=float, default=1.0, metavar='DEG')
    q.add_argument('--speed', type=float, default=0.5, metavar='MPS',
                   help='drive speed for the time estimate')
    q.add_argument('--accel', type=float, default=0.5, metavar='MPS2')
    q.add_argument('--corrected', action='store_true',
                   help='also predict the course-corrected drive from the chosen pose')
    q.add_argument('--margin', type=float, metavar='DEG|M',
                   help="objective time: required opening beyond the threshold (deg for doors, "
                        "m for drawers; default 5 deg / 0.03 m)")
    q.add_argument('--allow-door-hits', action='store_true',
                   help='also consider start poses whose door leaf sweeps through the base')
    q.add_argument('--as-door-opener', action='store_true',
                   help="the pose door_opener picks when theta3_0 and gamma are 'auto' "
                        '(fastest to success with its braking, wall and leaf clearance; '
                        'uses --speed, --accel, --step; ignores --objective)')
    q.add_argument('--json', action='store_true')
    _add_free_space_args(q)
    q.set_defaults(func=_guard(cmd_plan))

    c = subparsers.add_parser('correct',
                              help='the paper\'s 16 start poses: straight vs course-corrected')
    _add_object_args(c)
    c.add_argument('--json', action='store_true')
    c.add_argument('--plot-dir', metavar='DIR',
                   help='write a top view of each corrected vs straight path (16 PNGs)')
    c.set_defaults(func=_guard(cmd_correct))


def _add_free_space_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--corridor', type=float, metavar='WIDTH_M',
                        help='free space: a hall of this width along the door\'s wall')
    parser.add_argument('--free-space', metavar='"x,y;x,y;..."',
                        help='free-space polygon in the door frame (metres)')
