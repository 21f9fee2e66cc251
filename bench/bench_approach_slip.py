#!/usr/bin/env python3
"""The human-door demo trial with the simulated base's odometry slipping: per slip setting, the
base's pose error where the approach ended (ground truth against odometry), the time the grasp
took (the guarded search included), whether the search ran, the outcome, the door's peak
(ground truth), and /door_opening/start to the success opening (ground truth).

    python bench/bench_approach_slip.py [--settings 0,0,0,0 0.015,0.03,0.002,0.005 ...]

A setting is wheel_slip_fraction, yaw_slip_fraction, encoder_noise_m_per_sqrt_m,
encoder_noise_rad_per_sqrt_rad (sim_world's parameters); each runs on a fresh stack.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import threading
import time
from pathlib import Path

from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from atrv_common.profiles import load_objects
from atrv_trials.trial_runner import _LATCHED, TrialRunner
from atrv_trials.trial_stack import StackError, bench_stack
from door_opening_behavior.approach import Pose2D
from door_opening_behavior.conversions import yaw_from_quaternion
from door_opening_behavior.kinematics import success_threshold

SLIP_NAMES = ('wheel_slip_fraction', 'yaw_slip_fraction', 'encoder_noise_m_per_sqrt_m',
              'encoder_noise_rad_per_sqrt_rad')
DEFAULT_SETTINGS = ('0,0,0,0', '0.01,0.02,0.001,0.002', '0.015,0.03,0.002,0.005',
                    '0.02,0.05,0.003,0.01')


def one_trial(setting: tuple[float, ...], out: Path, timeout_s: float,
              opener: dict[str, object] | None = None) -> dict[str, object]:
    stack = bench_stack(out, {'door_opener': {'object_profile': 'human', **(opener or {})},
                              'sim_world': dict(zip(SLIP_NAMES, setting))})
    target = success_threshold(load_objects()['human'])
    lock = threading.Lock()
    truth: list[tuple[float, Pose2D, float]] = []
    odom: list[tuple[float, Pose2D]] = []
    phases: list[tuple[float, str]] = []
    collisions: list[tuple[float, str]] = []
    runner = None
    try:
        runner = TrialRunner(stack.allocate(), name='bench_approach_slip')

        def on_truth(msg):
            pos = dict(zip(msg.name, msg.position))
            with lock:
                truth.append((time.monotonic(), Pose2D(pos['base_x'], pos['base_y'],
                                                       pos['base_yaw']), pos['door_hinge']))

        def on_odom(msg):
            p, q = msg.pose.pose.position, msg.pose.pose.orientation
            pose = Pose2D(p.x, p.y, yaw_from_quaternion(q.x, q.y, q.z, q.w))
            with lock:
                odom.append((time.monotonic(), pose))

        def on_phase(msg):
            with lock:
                phases.append((time.monotonic(), msg.data))

        def on_event(msg):
            with lock:
                collisions.append((time.monotonic(), msg.data))
        node = runner.node
        node.create_subscription(JointState, '/sim/ground_truth', on_truth, 100)
        node.create_subscription(Odometry, '/odom', on_odom, 100)
        node.create_subscription(String, '/door_opening/phase', on_phase, _LATCHED)
        node.create_subscription(String, '/sim/events', on_event, 100)
        stack.start(runner.is_up, runner.startup)
        ok, message = runner.start_trial_when_ready(60.0)
        t_start = runner.start_asked_s
        if not ok:
            raise StackError('door_opener', f'refused: {message}')
        if not runner.wait_result_after(t_start, timeout_s, stack.check_alive):
            raise StackError('door_opener', f'no result within {timeout_s:.0f} s')
        kv = {v.key: v.value for v in runner.result.values}
        with lock:
            entered = [(t, p) for t, p in phases if t >= t_start]
            t_arm = next((t for t, p in entered if p == 'position_arm'), math.nan)
            t_grasp = next((t for t, p in entered if p == 'grasp'), math.nan)
            t_after = next((t for t, p in entered if p in ('disengage', 'aborted')), math.nan)
            t_drive = next((t for t, p in entered if p == 'drive_away'), math.inf)
            # odom -> world from the first samples, the base at rest before the start
            odom_to_world = truth[0][1].compose(odom[0][1].inverse())
            truth_at = min(truth, key=lambda s: abs(s[0] - t_arm))[1]
            odom_at = min(odom, key=lambda s: abs(s[0] - t_arm))[1]
            believed = odom_to_world.compose(odom_at)
            err = truth_at.relative_to(believed)
            crossed = next((t for t, _, v in truth if t >= t_drive and v >= target), math.nan)
            peak = max(v for t, _, v in truth if t >= t_start)
            touched = [c for t, c in collisions if t_start <= t <= t_arm
                       and c.startswith('collision')]
            grasp_events = [f'{t - t_grasp:+.2f} s {c}' for t, c in collisions
                            if c.startswith(('grasp', 'breakaway'))]
            phase_times = [f'{t - t_grasp:+.2f} s {p}' for t, p in entered]
        notes = kv.get('notes', '')
        return {'setting': setting, 'outcome': kv['outcome'], 'reason': kv['reason'],
                'err_mm': 1000.0 * math.hypot(err.x_m, err.y_m),
                'err_deg': math.degrees(err.yaw_rad), 'grasp_s': t_after - t_grasp,
                'searched': 'guarded search' in notes, 'peak_deg': math.degrees(peak),
                'success_truth_s': crossed - t_start, 'touched': touched,
                'events': grasp_events, 'phase_times': phase_times,
                'found': next((n for n in notes.split('; ') if 'found by the search' in n), '')}
    finally:
        if runner is not None:
            runner.close()
        stack.stop()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--settings', nargs='+', default=list(DEFAULT_SETTINGS))
    ap.add_argument('--timeout-s', type=float, default=150.0)
    ap.add_argument('--opener', nargs='*', default=[], metavar='NAME=VALUE',
                    help='door_opener parameters (numbers)')
    ap.add_argument('--verbose', action='store_true', help='the grasp events of a failure')
    args = ap.parse_args()
    print('wheel  yaw    noise_m noise_rad | base off (truth vs odom) | grasp s search | '
          'outcome   peak  start->eq.9 s')
    with tempfile.TemporaryDirectory(prefix='bench_approach_slip_') as tmp:
        for i, text in enumerate(args.settings):
            setting = tuple(float(v) for v in text.split(','))
            try:
                opener = {k: float(v) for k, v in (a.split('=', 1) for a in args.opener)}
                r = one_trial(setting, Path(tmp) / str(i), args.timeout_s, opener)
            except StackError as exc:
                print(f'{text}: stack failed: {exc}', file=sys.stderr)
                return 2
            print(f'{setting[0]:<6} {setting[1]:<6} {setting[2]:<7} {setting[3]:<9} | '
                  f'{r["err_mm"]:6.1f} mm {r["err_deg"]:+6.2f} deg       | '
                  f'{r["grasp_s"]:6.2f}  {"yes" if r["searched"] else "no ":3s}   | '
                  f'{r["outcome"]:9s} {r["peak_deg"]:5.1f} {r["success_truth_s"]:6.2f}'
                  + (f'   touched {r["touched"]}' if r['touched'] else ''))
            if r['found']:
                print(f'    {r["found"]}')
            if r['outcome'] != 'success':
                print(f'    {r["reason"]}')
            if args.verbose:
                print('    ' + '\n    '.join(r['events'] + r['phase_times']))
    return 0


if __name__ == '__main__':
    sys.exit(main())
