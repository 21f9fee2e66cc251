#!/usr/bin/env python3
"""Benchmark: arm_driver on arm_emulator — /joint_states rate and jitter, CAN round trips.

Starts the two real executables on their own ROS domain (loopback only), listens to
/joint_states for `--seconds`, reads the driver's own round-trip statistics from /diagnostics,
and separately times `--requests` GETs from an in-process PowerCubeBus against an emulator on a
pty (transport only, no ROS). Prints figures; asserts nothing.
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


def ros_part(seconds: float) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    from atrv_trials.spun_node import SpunNode

    lease = allocate_domain()
    tmp = Path(tempfile.mkdtemp(prefix='bench_arm_'))
    procs = ProcessGroup(lease.domain_id, tmp, install=find_install_dir(REPO), cwd=REPO)
    ros = SpunNode(lease.domain_id, 'bench_arm')
    node = ros.node
    arrivals: list[float] = []
    diags: dict[str, dict[str, str]] = {}
    node.create_subscription(JointState, '/joint_states',
                             lambda m: arrivals.append(time.monotonic()), 100)

    def on_diag(msg):
        for s in msg.status:
            diags[s.name] = {kv.key: kv.value for kv in s.values} | {'_msg': s.message}
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    try:
        start_emulated_arm(procs, tmp, REPO / 'config/sim.yaml')
        wait_until(lambda: diags.get('arm_driver: controller', {}).get('_msg') == 'active',
                   40, 'driver active')
        arrivals.clear()
        time.sleep(seconds)  # the measurement window itself
        stamps = list(arrivals)
        gaps_ms = [(b - a) * 1e3 for a, b in zip(stamps, stamps[1:])]
        rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
        print(f'/joint_states: {len(stamps)} msgs in {seconds:.1f} s -> {rate:.1f} Hz '
              f'(configured 125 Hz)')
        print(f'  inter-arrival ms: mean {statistics.mean(gaps_ms):.2f}  '
              f'std {statistics.pstdev(gaps_ms):.2f}  p50 {percentile(gaps_ms, 50):.2f}  '
              f'p99 {percentile(gaps_ms, 99):.2f}  max {max(gaps_ms):.2f}')
        for name, values in sorted(diags.items()):
            if name.endswith(' module'):
                print(f'  {name}: CAN RTT p50 {values.get("rtt_p50_ms")} ms  '
                      f'p99 {values.get("rtt_p99_ms")} ms  requests {values.get("requests")}  '
                      f'timeouts {values.get("timeouts")}')
        ctl = diags.get('arm_driver: controller', {})
        print(f'  driver polls {ctl.get("polls")}  poll overruns {ctl.get("poll_overruns")}')
    finally:
        ros.close()
        procs.stop_all()
        lease.release()


def transport_part(requests: int) -> None:
    from atrv_common.config_files import config_file
    from atrv_sim.arm_wiring import load_arm_wiring
    from atrv_sim.plant import KinematicArm
    from atrv_sim.powercube_emulator import (
        PowerCubeEmulator,
        PowerCubeEmulatorConfig,
        PowerCubeModuleConfig,
    )
    from atrv_sim.pty_device import PtyDevice
    from atrv_sim.slcan_adapter import SlcanAdapter
    from clutch_arm_driver.powercube_bus import BusConfig, PowerCubeBus
    from clutch_arm_driver.powercube_codec import Param

    wiring = load_arm_wiring(config_file('sim.yaml'))
    joints, ids = list(wiring.joint_names), wiring.module_ids
    tmp = Path(tempfile.mkdtemp(prefix='bench_can_'))
    dev = PtyDevice(tmp / 'can0')
    adapter = SlcanAdapter(dev)
    emu = PowerCubeEmulator(adapter, KinematicArm(joints), PowerCubeEmulatorConfig(tuple(
        PowerCubeModuleConfig(m, j) for m, j in zip(ids, joints)), bitrate=wiring.can_bitrate))
    adapter.start()
    emu.start()
    bus = PowerCubeBus(BusConfig(interface='slcan', channel=str(tmp / 'can0'),
                                 reply_timeout_s=0.1))
    bus.open()
    try:
        single = []
        for i in range(requests):
            t0 = time.perf_counter()
            bus.get(ids[i % len(ids)], Param.ACT_POS)
            single.append((time.perf_counter() - t0) * 1e3)
        cycles = []
        for _ in range(requests // 3):
            t0 = time.perf_counter()
            bus.poll(list(ids))
            cycles.append((time.perf_counter() - t0) * 1e3)
        print(f'CAN request round trip (in-process PowerCubeBus -> slcan pty -> emulator), '
              f'{requests} GETs: p50 {percentile(single, 50):.2f} ms  '
              f'p99 {percentile(single, 99):.2f} ms  max {max(single):.2f} ms')
        print(f'pipelined 3-module poll cycle, {len(cycles)} cycles: '
              f'p50 {percentile(cycles, 50):.2f} ms  p99 {percentile(cycles, 99):.2f} ms')
        print(f'  timeouts {sum(s.timeouts for s in bus.module_stats.values())}')
    finally:
        bus.close()
        emu.stop()
        adapter.stop()
        dev.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=5.0)
    parser.add_argument('--requests', type=int, default=1500)
    args = parser.parse_args()
    transport_part(args.requests)
    ros_part(args.seconds)


if __name__ == '__main__':
    main()
