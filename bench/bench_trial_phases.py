#!/usr/bin/env python3
"""A whole trial's time, phase by phase, on the real simulated stack: N demo trials of the human
door from the demo's start pose (config/sim.yaml, the planner's theta3(0) and gamma), each on a
fresh stack (bench_door_opening.one_trial). Prints per phase the median and max seconds, then
/door_opening/start to the success opening (ground truth), drive_away start to the success
opening, and start to `done` (pins re-engaged). Goals: <= 10 s, <= 1.3 s, <= 14 s.

    python bench/bench_trial_phases.py [--trials 5] [--object human] [-p backoff_m:=0.0]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
from pathlib import Path

from bench_door_opening import one_trial

from atrv_trials.trial_stack import StackError

PHASES = ('approach', 'position_arm', 'grasp', 'disengage', 'drive_away', 'release',
          'reengage')
GOALS_S = {'start -> success opening': 10.0, 'drive_away start -> success opening': 1.3,
           'start -> done': 14.0}


def phase_durations(entered: list[tuple[float, str]]) -> dict[str, float]:
    """Seconds spent in each phase, from the times the phases were entered (since the start)."""
    out: dict[str, float] = {}
    for (t, phase), (t_next, _) in zip(entered, entered[1:]):
        out[phase] = out.get(phase, 0.0) + t_next - t
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--trials', type=int, default=5)
    ap.add_argument('--object', default='human')
    ap.add_argument('--timeout-s', type=float, default=150.0)
    ap.add_argument('--stack-retries', type=int, default=2)
    ap.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                    help="a door_opener parameter over sim.yaml's (a number)")
    args = ap.parse_args()
    door_opener = {}
    for item in args.param:
        key, sep, value = item.partition(':=')
        if not sep:
            ap.error(f'-p takes NAME:=VALUE, got {item!r}')
        door_opener[key] = float(value)
    rows = []
    with tempfile.TemporaryDirectory(prefix='bench_trial_phases_') as tmp:
        for i in range(args.trials):
            for attempt in range(args.stack_retries + 1):
                try:
                    r = one_trial(args.object, Path(tmp) / f'{i}-{attempt}', args.timeout_s,
                                  door_opener)
                    break
                except StackError as exc:
                    # a stack that did not come up ran no trial (a loaded machine: homing or
                    # an activation timing out); another one is brought up
                    print(f'#{i}: stack failed: {exc}', file=sys.stderr)
            else:
                return 2
            entered = r['phases']
            done = next((t for t, p in entered if p == 'done'), float('nan'))
            row = phase_durations(entered)
            row['start -> success opening'] = r['success_truth_s']
            row['drive_away start -> success opening'] = r['to_success_truth_s']
            row['start -> done'] = done
            rows.append(row)
            print(f"#{i}: {r['outcome']}; " + ', '.join(f'{p} {row[p]:.2f}' for p in PHASES
                                                       if p in row), flush=True)
            if r['outcome'] != 'success':
                print(f"#{i}: not a success: {r['reason']}", file=sys.stderr)
    print(f'\n{args.object} door, simulated stack, wall clock, {len(rows)} trials')
    print(f'{"":38} {"median_s":>9} {"max_s":>7}')
    for key in PHASES + tuple(GOALS_S):
        values = [r[key] for r in rows if key in r and math.isfinite(r[key])]
        if not values:
            continue
        goal = f'   (goal <= {GOALS_S[key]:.1f} s)' if key in GOALS_S else ''
        print(f'{key:38} {statistics.median(values):9.2f} {max(values):7.2f}{goal}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
