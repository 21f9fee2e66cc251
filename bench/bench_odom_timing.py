#!/usr/bin/env python3
"""Benchmark: where /odom pauses come from on the simulated stack during a trial.

Brings up the sim variant (as bench_door_opening does, without the recorder), starts one trial
and records, until its result (or `--seconds`):
- /odom as this process receives it (arrival) and as base_bridge stamped it (header: the
  bridge's receive time of the rFLEX report pair);
- base_bridge's /diagnostics `report_gap_max_s` (largest gap between reports on the host
  clock, per diagnostics period) and `rflex_report_gap_max_s` (the same from the timestamps
  the rFLEX emulator wrote into the reports);
- sim_world's real-time factor and overrun count.
A gap in the rFLEX's own timestamps means the emulator did not send (its thread in sim_world
starved); a gap on the host clock only means the bytes or the bridge's reader were late; a
gap in arrival only, not in the header stamps, is delivery to this process.

    python bench/bench_odom_timing.py [--seconds 40]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry

from atrv_trials.trial_runner import TrialRunner
from atrv_trials.trial_stack import StackError, bench_stack


def gaps(times: list[float]) -> list[float]:
    return [b - a for a, b in zip(times, times[1:])]


def describe(label: str, values: list[float]) -> str:
    if not values:
        return f'  {label}: none'
    ordered = sorted(values)
    p99 = ordered[min(len(ordered) - 1, int(0.99 * (len(ordered) - 1)))]
    return (f'  {label}: p50 {statistics.median(values) * 1000:.0f} ms, p99 {p99 * 1000:.0f} '
            f'ms, max {max(values) * 1000:.0f} ms, > 0.3 s: {sum(v > 0.3 for v in values)}')


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=40.0, help='longest recording after start')
    ap.add_argument('--object', default='human')
    args = ap.parse_args()
    lock = threading.Lock()
    arrivals: list[float] = []
    stamps: list[float] = []
    bridge: list[tuple[float, float, float]] = []   # arrival, host gap, rFLEX gap
    sim: list[tuple[float, float, int, float, float]] = []  # arrival, RTF, overruns, gaps
    with tempfile.TemporaryDirectory(prefix='bench_odom_timing_') as tmp:
        out = Path(tmp)
        stack = bench_stack(out, {'door_opener': {'object_profile': args.object}})
        runner = None
        try:
            runner = TrialRunner(stack.allocate(), name='bench_odom_timing')

            def on_odom(msg: Odometry) -> None:
                with lock:
                    arrivals.append(time.monotonic())
                    stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)

            def on_diag(msg: DiagnosticArray) -> None:
                now = time.monotonic()
                for st in msg.status:
                    kv = {v.key: v.value for v in st.values}
                    with lock:
                        if st.name == 'base_bridge: rflex' and 'report_gap_max_s' in kv:
                            bridge.append((now, float(kv['report_gap_max_s']),
                                           float(kv['rflex_report_gap_max_s'])))
                        elif st.name == 'sim_world':
                            sim.append((now, float(kv['real_time_factor']),
                                        int(kv['overruns']),
                                        float(kv['physics_loop_gap_max_s']),
                                        float(kv.get('rflex_loop_gap_max_s', 'nan'))))

            runner.node.create_subscription(Odometry, '/odom', on_odom, 100)
            runner.node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 50)
            stack.start(runner.is_up, runner.startup)
            ok, message = runner.start_trial_when_ready(60.0)
            if not ok:
                raise StackError('door_opener', f'refused: {message}')
            t_start = time.monotonic()
            runner.wait_result_after(t_start, args.seconds, stack.check_alive, poll_s=0.1)
            t_end = time.monotonic()
            kv = {v.key: v.value for v in runner.result.values} if runner.result else {}
        except StackError as exc:
            print(f'stack failed: {exc}', file=sys.stderr)
            return 2
        finally:
            if runner is not None:
                runner.close()
            stack.stop()
    with lock:
        window = [i for i, t in enumerate(arrivals) if t_start <= t <= t_end]
        arr = [arrivals[i] for i in window]
        stp = [stamps[i] for i in window]
        br = [b for b in bridge if t_start <= b[0] <= t_end + 1.0]
        sm = [s for s in sim if t_start <= s[0] <= t_end + 1.0]
    print(f'/odom during one trial ({t_end - t_start:.1f} s from /door_opening/start; outcome '
          f"{kv.get('outcome', 'none')}, reason {kv.get('reason', '')!r})")
    print(describe('arrival here', gaps(arr)))
    print(describe('bridge header stamps', gaps(stp)))
    if br:
        print(f'  bridge, per diagnostics period: report gap on the host clock max '
              f'{max(b[1] for b in br) * 1000:.0f} ms, on the rFLEX clock max '
              f'{max(b[2] for b in br) * 1000:.0f} ms ({len(br)} periods)')
        for b in br:
            if b[1] > 0.3 or b[2] > 0.3:
                near = min(sm, key=lambda s, t=b[0]: abs(s[0] - t)) if sm else None
                print(f'    at +{b[0] - t_start:5.1f} s: host {b[1] * 1000:.0f} ms, '
                      f'rFLEX {b[2] * 1000:.0f} ms' + (
                          f'; sim_world then: RTF {near[1]:.2f}, physics loop gap '
                          f'{near[3] * 1000:.0f} ms, rFLEX emulator loop gap '
                          f'{near[4] * 1000:.0f} ms' if near else ''))
    if sm:
        print(f'  sim_world: real-time factor min {min(s[1] for s in sm):.2f}, overruns '
              f'{sm[0][2]} -> {sm[-1][2]}, physics loop gap max '
              f'{max(s[3] for s in sm) * 1000:.0f} ms, rFLEX emulator loop gap max '
              f'{max(s[4] for s in sm) * 1000:.0f} ms')
    print(f'  machine load average (1 min) at the end: {os.getloadavg()[0]:.1f} '
          f'on {os.cpu_count()} cores')
    return 0


if __name__ == '__main__':
    sys.exit(main())
