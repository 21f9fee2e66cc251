#!/usr/bin/env python3
"""Benchmark: grasp-loss detection latency, plate slips off -> /arm/gripper/attached false.

Starts arm_emulator + arm_driver (real executables, own ROS domain, loopback only), attaches,
then `--cycles` times toggles /sim/fault/weak_magnet (on the kinematic arm: the magnet holds
nothing) and times, from sending the fault request, the arrival of attached=false and, after
clearing it, of attached=true. The path measured: service -> plant -> Firmata emulator sampling
(19 ms) -> pty -> FirmataLink -> driver loop (125 Hz) -> DDS. The door_opener adds up to one
tick (20 ms at 50 Hz) on top. Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

from atrv_common.waiting import wait_until  # noqa: E402

sys.path.insert(0, str(REPO / 'tests'))
from atrv_trials.processes import (  # noqa: E402
    ProcessGroup,
    allocate_domain,
    find_install_dir,
)
from clutch_arm_driver.powercube_bus import percentile  # noqa: E402
from rosharness import start_emulated_arm  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--cycles', type=int, default=30)
    args = parser.parse_args()

    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Bool
    from std_srvs.srv import SetBool

    from atrv_trials.spun_node import SpunNode

    lease = allocate_domain()
    tmp = Path(tempfile.mkdtemp(prefix='bench_grasp_'))
    procs = ProcessGroup(lease.domain_id, tmp, install=find_install_dir(REPO), cwd=REPO)
    ros = SpunNode(lease.domain_id, 'bench_grasp', threads=2)
    node = ros.node
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)
    attached: list[tuple[float, bool]] = []
    node.create_subscription(Bool, '/arm/gripper/attached',
                             lambda m: attached.append((time.monotonic(), m.data)), latched)
    status: dict[str, str] = {}
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: status.update(
        {s.name: s.message for s in m.status}), 10)
    def call(name: str, data: bool):
        client = ros.client(SetBool, name)   # kept: a new client's first reply can be lost
        wait_until(client.service_is_ready, 20, name)
        sent = time.monotonic()   # the change may be published before the reply arrives
        future = client.call_async(SetBool.Request(data=data))
        wait_until(future.done, 10, f'{name} reply')
        return sent, future.result()

    def wait_value(value: bool, after: float) -> float:
        def seen():
            return next((t for t, v in list(attached) if t >= after and v is value), None)
        wait_until(lambda: seen() is not None, 5, f'attached {value}')
        return seen() - after

    try:
        start_emulated_arm(procs, tmp, REPO / 'config/sim.yaml')
        wait_until(lambda: status.get('arm_driver: controller') == 'active', 40, 'driver active')
        t_on, reply = call('/arm/gripper/set_attached', True)
        assert reply.success, reply.message
        lost_ms, regained_ms = [], []
        for _ in range(args.cycles):
            t, _ = call('/sim/fault/weak_magnet', True)
            lost_ms.append(wait_value(False, t) * 1e3)
            t, _ = call('/sim/fault/weak_magnet', False)
            regained_ms.append(wait_value(True, t) * 1e3)
        for label, xs in (('contact lost -> attached false', lost_ms),
                          ('contact back -> attached true', regained_ms)):
            print(f'{label}, {len(xs)} cycles: mean {statistics.mean(xs):.1f} ms  '
                  f'p50 {percentile(xs, 50):.1f} ms  p99 {percentile(xs, 99):.1f} ms  '
                  f'max {max(xs):.1f} ms')
        print(f'set_attached(true) with contact confirmed: reply "{reply.message}"')
    finally:
        ros.close()
        procs.stop_all()
        lease.release()


if __name__ == '__main__':
    main()
