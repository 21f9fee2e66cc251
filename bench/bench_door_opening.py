#!/usr/bin/env python3
"""Door-opening timing on the real simulated stack: seconds from drive_away start to the
success angle (by /sim/ground_truth, and as door_opener reports it) and for the whole trial,
per object with the planner's start pose (gamma = auto), drive 1 m/s and 1 m/s^2 from
config/sim.yaml. Goal: <= 2.0 s drive-away for the human door.

Each trial brings up bringup.yaml's sim variant without the trial_recorder (sim_world,
arm_driver, base_bridge, door_opener, the lifecycle manager) as real processes in a domain of
their own (trial_stack, as `door_trials demo` does), and ends them by PID.

    python bench/bench_door_opening.py [--objects human cage] [--repeats 3]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

from sensor_msgs.msg import JointState
from std_msgs.msg import String

from atrv_common.profiles import load_objects
from atrv_trials.trial_runner import _LATCHED, TrialRunner
from atrv_trials.trial_stack import StackError, bench_stack
from door_opening_behavior.kinematics import success_threshold


def one_trial(name: str, out: Path, timeout_s: float,
              door_opener: dict[str, object] | None = None) -> dict[str, object]:
    """One trial on a fresh stack: the result's figures, plus `phases` (each phase entered,
    with its wall-clock time since the start service answered) and `success_truth_s` (the
    ground truth passing the target, since the start). `door_opener`: parameters set over
    sim.yaml's."""
    stack = bench_stack(out, {'door_opener': {**(door_opener or {}), 'object_profile': name}})
    profile = load_objects()[name]
    joint = 'drawer_slide' if profile.kind == 'drawer' else 'door_hinge'
    target = success_threshold(profile)
    lock = threading.Lock()
    truth: list[tuple[float, float]] = []
    phases: list[tuple[float, str]] = []
    runner = None
    try:
        runner = TrialRunner(stack.allocate(), name='bench_door_opening')

        def on_truth(msg):
            with lock:
                truth.append((time.monotonic(), dict(zip(msg.name, msg.position))[joint]))

        def on_phase(msg):
            with lock:
                phases.append((time.monotonic(), msg.data))
        runner.node.create_subscription(JointState, '/sim/ground_truth', on_truth, 100)
        runner.node.create_subscription(String, '/door_opening/phase', on_phase, _LATCHED)
        stack.start(runner.is_up, runner.startup)
        ok, message = runner.start_trial_when_ready(60.0)
        t_start = runner.start_asked_s
        if not ok:
            raise StackError('door_opener', f'refused: {message}')
        if not runner.wait_result_after(t_start, timeout_s, stack.check_alive):
            raise StackError('door_opener', f'no result within {timeout_s:.0f} s')
        t_result = runner.result_stamp
        kv = {v.key: v.value for v in runner.result.values}
        with lock:
            t_drive = next((t for t, p in phases if t >= t_start and p == 'drive_away'),
                           math.inf)
            crossed = next((t for t, v in truth if t >= t_drive and v >= target), math.nan)
            peak = max(v for t, v in truth if t >= t_start)
            entered = [(t - t_start, p) for t, p in phases if t >= t_start]
        unit = 'm' if profile.kind == 'drawer' else 'rad'
        return {'object': name, 'outcome': kv['outcome'], 'reason': kv['reason'],
                'planned': message,
                'to_success_truth_s': crossed - t_drive,
                'to_success_reported_s': float(kv['time_to_success_s'] or 'nan'),
                'drive_away_s': float(kv['drive_away_s'] or 'nan'),
                'trial_s': t_result - t_start, 'trial_reported_s': float(kv['trial_s']),
                'peak_truth': peak, 'max_estimate': float(kv[f'max_opening_{unit}']),
                'predicted_max': float(kv[f'predicted_max_opening_{unit}'] or 'nan'),
                'target': target, 'unit': unit, 'phases': entered,
                'success_truth_s': crossed - t_start}
    finally:
        if runner is not None:
            runner.close()
        stack.stop()


def _fmt(value: float, unit: str) -> str:
    return f'{math.degrees(value):7.1f}d' if unit == 'rad' else f'{value:7.3f}m'


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--objects', nargs='+', default=['human'])
    ap.add_argument('--repeats', type=int, default=1)
    ap.add_argument('--timeout-s', type=float, default=150.0)
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix='bench_door_opening_') as tmp:
        for name in args.objects:
            for i in range(args.repeats):
                try:
                    rows.append(one_trial(name, Path(tmp) / f'{name}-{i}', args.timeout_s))
                except StackError as exc:
                    print(f'{name} #{i}: stack failed: {exc}', file=sys.stderr)
                    return 2
                r = rows[-1]
                print(f"{name} #{i}: {r['outcome']}; {r['planned']}", flush=True)
    print('\nsimulated stack (sim_world + arm_driver + base_bridge + door_opener), wall clock')
    print(f'{"object":8} {"outcome":8} {"to_success_truth_s":>18} {"reported_s":>10} '
          f'{"drive_away_s":>12} {"trial_s":>7} {"peak_truth":>10} {"estimate":>9} '
          f'{"predicted":>9} {"target":>8}')
    for r in rows:
        u = r['unit']
        print(f"{r['object']:8} {r['outcome']:8} {r['to_success_truth_s']:18.2f} "
              f"{r['to_success_reported_s']:10.2f} {r['drive_away_s']:12.2f} "
              f"{r['trial_s']:7.1f} {_fmt(r['peak_truth'], u):>10} "
              f"{_fmt(r['max_estimate'], u):>9} {_fmt(r['predicted_max'], u):>9} "
              f"{_fmt(r['target'], u):>8}")
    human = [r['to_success_truth_s'] for r in rows if r['object'] == 'human']
    if human:
        print(f'\nhuman door, drive_away start -> eq. 9 angle (ground truth): median '
              f'{statistics.median(human):.2f} s over {len(human)} (goal <= 2.0 s)')
    return 0 if all(r['outcome'] == 'success' for r in rows) else 1


if __name__ == '__main__':
    sys.exit(main())
