#!/usr/bin/env python3
"""Benchmark: how long the simulated base takes to stop from drive speed on each stop path.

sim_world (the MuJoCo base behind the rFLEX emulator) and base_bridge run as real processes;
this script drives the base along open floor at `--speed` on /cmd_vel (20 Hz, as door_opener
does) and, once the ground truth says it is at speed, injects one fault:
- e-stop: /e_stop true (the bridge ramps to zero at e_stop_decel_mps2, then the brake), once
  with the emulated brake stopping the base and once with it only disabling the drive;
- bridge SIGKILL: nothing commands any more; the rFLEX's own failsafe (command_timeout_s)
  stops the base;
- lost port: /sim/fault/rflex_port false, the same failsafe.
It prints, per path, the time from the fault to the base stopped (ground-truth speed below
1 cm/s, from sim_world's 50 Hz /sim/ground_truth stamps) and the distance rolled meanwhile.

Run: `export VENV=/work/main/.venv; source scripts/env.sh; python bench/bench_base_stopping.py`
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
STOPPED_MPS = 0.01


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--speed', type=float, default=1.0, help='drive speed, m/s (sim max 1)')
    parser.add_argument('--runs', type=int, default=1, help='runs per path')
    args = parser.parse_args()

    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool
    from std_srvs.srv import SetBool, Trigger

    from atrv_common.waiting import wait_until
    from atrv_trials.processes import ProcessGroup, allocate_domain
    from atrv_trials.spun_node import SpunNode

    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)
    params = REPO / 'config' / 'sim.yaml'
    lease = allocate_domain()
    tmp = Path(tempfile.mkdtemp(prefix='bench_base_stopping_'))
    results: list[tuple[str, float, float, str]] = []

    def run_stack(brake_stops_motion: bool, paths: list[str]) -> None:
        group = ProcessGroup(lease.domain_id, tmp / f'logs-{brake_stops_motion}', cwd=REPO)
        group.log_dir.mkdir(parents=True, exist_ok=True)
        ros = None
        stop = threading.Event()
        try:
            group.start('atrv_sim', 'sim_world', params_file=params, ros_args=[
                '-p', f'device_dir:={tmp}', '-p', 'start_mode:=pose', '-p', 'start_x_m:=-3.0',
                '-p', 'start_y_m:=3.0', '-p', 'start_yaw_rad:=0.0',
                '-p', f'brake_stops_motion:={str(brake_stops_motion).lower()}'])
            wait_until(lambda: (tmp / 'rflex').exists(), 30.0, 'the emulated rFLEX')
            bridge_args = ['-p', f'port:={tmp / "rflex"}']
            bridge = group.start('atrv_base_bridge', 'base_bridge', params_file=params,
                                 ros_args=bridge_args)
            ros = SpunNode(lease.domain_id, 'bench_base_stopping')
            node = ros.node
            truth: list[tuple[float, float, float]] = []   # stamp, speed, distance so far
            lock = threading.Lock()
            diag: dict[str, str] = {}

            def on_truth(msg: JointState) -> None:
                i, j = msg.name.index('base_x'), msg.name.index('base_y')
                speed = math.hypot(msg.velocity[i], msg.velocity[j])
                stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                with lock:
                    travelled = truth[-1][2] + speed * (stamp - truth[-1][0]) if truth else 0.0
                    truth.append((stamp, speed, travelled))

            def on_diag(msg: DiagnosticArray) -> None:
                for st in msg.status:
                    if st.name == 'base_bridge: rflex':
                        diag.clear()
                        diag.update({kv.key: kv.value for kv in st.values})

            node.create_subscription(JointState, '/sim/ground_truth', on_truth, 100)
            node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
            cmd = node.create_publisher(Twist, '/cmd_vel', 10)
            e_stop = node.create_publisher(Bool, '/e_stop', latched)
            speed_cmd = [0.0]

            def command() -> None:
                msg = Twist()
                while not stop.wait(0.05):
                    msg.linear.x = speed_cmd[0]
                    cmd.publish(msg)

            commander = threading.Thread(target=command, daemon=True)
            commander.start()
            wait_until(lambda: diag.get('reports_rx', '0') != '0', 30.0, 'the bridge reporting')

            def call(name: str, srv, request) -> None:
                ros.call_service(srv, name, request, timeout_s=5.0)

            def latest_speed() -> float:
                with lock:
                    return truth[-1][1] if truth else math.nan

            for path in paths:
                for _ in range(args.runs):
                    speed_cmd[0] = 0.0
                    call('/sim/reset', Trigger, Trigger.Request())
                    wait_until(lambda: latest_speed() < STOPPED_MPS, 5.0, 'at rest')
                    wait_until(lambda: diag.get('active_source') in ('none', 'autonomy')
                               and diag.get('link_lost') == 'False', 10.0, 'the bridge ready')
                    speed_cmd[0] = args.speed
                    wait_until(lambda: latest_speed() > args.speed - 0.02, 5.0, 'at speed')
                    t0 = time.time()
                    if path.startswith('e-stop'):
                        e_stop.publish(Bool(data=True))
                    elif path == 'bridge SIGKILL':
                        os.kill(bridge.pid, signal.SIGKILL)
                    else:
                        call('/sim/fault/rflex_port', SetBool, SetBool.Request(data=False))
                    wait_until(lambda t0=t0: any(s[0] > t0 and s[1] < STOPPED_MPS
                                                 for s in truth[-5:]), 10.0, 'the base stopped')
                    with lock:
                        after = [s for s in truth if s[0] >= t0]
                        before = [s for s in truth if s[0] < t0][-1]
                    stopped = next(s for s in after if s[1] < STOPPED_MPS)
                    note = ''
                    speed_cmd[0] = 0.0
                    if path.startswith('e-stop'):
                        wait_until(lambda: diag.get('last_stop_brake_reason') not in
                                   (None, 'none'), 5.0, 'the brake')
                        note = (f"brake set {diag['last_stop_brake_after_s']} s after the "
                                f"e-stop ({diag['last_stop_brake_reason']})")
                        e_stop.publish(Bool(data=False))
                    elif path == 'bridge SIGKILL':
                        bridge.popen.wait(5.0)
                        bridge = group.start('atrv_base_bridge', 'base_bridge',
                                             params_file=params, ros_args=bridge_args)
                        diag.clear()
                        wait_until(lambda: diag.get('reports_rx', '0') != '0', 30.0,
                                   'the bridge back')
                    else:
                        call('/sim/fault/rflex_port', SetBool, SetBool.Request(data=True))
                    results.append((path, stopped[0] - t0, stopped[2] - before[2], note))
                    print(f'  {path:28s} stopped after {stopped[0] - t0:5.2f} s, '
                          f'{stopped[2] - before[2]:4.2f} m  {note}', flush=True)
        finally:
            stop.set()
            if ros is not None:
                ros.close()
            group.stop_all()

    print(f'base stopping benchmark: from {args.speed:.2f} m/s on the MuJoCo base, '
          f'sim.yaml limits (e-stop decel, controller failsafe)')
    try:
        run_stack(True, ['e-stop (brake stops)', 'bridge SIGKILL', 'lost port'])
        run_stack(False, ['e-stop (brake coasts)'])
    finally:
        lease.release()
    print('summary (time to stopped, distance):')
    for path in dict.fromkeys(r[0] for r in results):
        times = [r[1] for r in results if r[0] == path]
        dists = [r[2] for r in results if r[0] == path]
        print(f'  {path:28s} {min(times):.2f}-{max(times):.2f} s, '
              f'{min(dists):.2f}-{max(dists):.2f} m')
    return 0


if __name__ == '__main__':
    sys.exit(main())
