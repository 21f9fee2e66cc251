#!/usr/bin/env python3
"""Benchmark: /cmd_vel -> serial latency of base_bridge, and its /odom rate.

The real base_bridge runs as its own process; this script holds the other ends in-process so
both timestamps come from one monotonic clock: an rclpy node publishing /cmd_vel (a new,
distinct speed each time) and an RflexEmulator on a pty recording when each speed arrives as a
parsed MOT_AXIS_SET_DIR pair. Prints p50/p95/p99/max latency and the /odom rate.

Run: `export VENV=/work/main/.venv; source scripts/env.sh; python bench/bench_base_bridge.py`
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q / 100.0 * (len(ordered) - 1))))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=300, help='at most 3000')
    parser.add_argument('--rate-hz', type=float, default=20.0)
    args = parser.parse_args()

    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry

    from atrv_common.waiting import wait_until
    from atrv_sim.plant import KinematicBase
    from atrv_sim.pty_device import PtyDevice
    from atrv_sim.rflex_emulator import RflexEmulator, RflexEmulatorConfig
    from atrv_trials.processes import ProcessGroup, allocate_domain
    from atrv_trials.spun_node import SpunNode

    lease = allocate_domain()
    tmp = Path(tempfile.mkdtemp(prefix='bench_base_bridge_'))
    device = PtyDevice(tmp / 'rflex')
    plant = KinematicBase()
    received: dict[int, float] = {}
    lock = threading.Lock()

    def on_command(t: float, v: float, _w: float) -> None:
        key = round(v * 10000)
        with lock:
            received.setdefault(key, t)

    # long own failsafe: the bench measures the bridge, not the emulator
    emulator = RflexEmulator(device, plant, RflexEmulatorConfig(command_timeout_s=2.0),
                             on_command=on_command)
    emulator.start()
    stop = threading.Event()

    def step() -> None:
        last = time.monotonic()
        while not stop.wait(0.005):
            now = time.monotonic()
            plant.step(now - last)
            last = now

    stepper = threading.Thread(target=step, daemon=True)
    stepper.start()
    group = ProcessGroup(lease.domain_id, tmp, cwd=REPO)
    ros = None
    try:
        # accel limit high so each new speed is reached in one step and is recognisable
        group.start('atrv_base_bridge', 'base_bridge', params_file=REPO / 'config' / 'sim.yaml',
                    ros_args=['-p', f'port:={tmp / "rflex"}', '-p', 'max_accel_mps2:=10.0',
                              '-p', 'max_speed_mps:=1.0'])
        ros = SpunNode(lease.domain_id, 'bench_base_bridge')
        node = ros.node
        odom_times: list[float] = []
        node.create_subscription(Odometry, '/odom', lambda _m: odom_times.append(time.monotonic()),
                                 50)
        pub = node.create_publisher(Twist, '/cmd_vel', 10)
        wait_until(lambda: pub.get_subscription_count() >= 1 and odom_times, 30.0,
                   'base_bridge up and reporting')

        published: dict[int, float] = {}
        period = 1.0 / args.rate_hz
        start = time.monotonic()
        odom_start = len(odom_times)
        for i in range(args.samples):
            v = 0.2 + 0.0002 * (i + 1)  # a distinct speed per message
            msg = Twist()
            msg.linear.x = v
            published[round(v * 10000)] = time.monotonic()
            pub.publish(msg)
            # keep a steady rate; jitter would only add samples at other phases
            time.sleep(max(0.0, start + (i + 1) * period - time.monotonic()))
        elapsed = time.monotonic() - start
        odom_count = len(odom_times) - odom_start
        time.sleep(0.3)
        with lock:
            latencies_ms = [(received[k] - t) * 1000 for k, t in published.items()
                            if k in received and received[k] >= t]
        print(f'base_bridge benchmark: {args.samples} /cmd_vel messages at {args.rate_hz:.0f} Hz')
        if latencies_ms:
            print(f'  cmd_vel -> serial (parsed at the emulator) latency: '
                  f'p50 {statistics.median(latencies_ms):.2f} ms, '
                  f'p95 {percentile(latencies_ms, 95):.2f} ms, '
                  f'p99 {percentile(latencies_ms, 99):.2f} ms, '
                  f'max {max(latencies_ms):.2f} ms  (n={len(latencies_ms)}, '
                  f'{len(published) - len(latencies_ms)} unmatched)')
        else:
            print('  no command reached the emulator')
        print(f'  /odom rate: {odom_count / elapsed:.2f} Hz over {elapsed:.1f} s '
              f'(report period requested 0.1 s)')
        gaps = [b - a for a, b in zip(odom_times[odom_start:], odom_times[odom_start + 1:])]
        if gaps:
            print(f'  /odom interval: p50 {statistics.median(gaps) * 1000:.1f} ms, '
                  f'max {max(gaps) * 1000:.1f} ms')
        return 0 if latencies_ms else 1
    finally:
        if ros is not None:
            ros.close()
        group.stop_all()
        stop.set()
        emulator.stop()
        device.close()
        lease.release()


if __name__ == '__main__':
    sys.exit(main())
