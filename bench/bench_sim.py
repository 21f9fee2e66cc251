#!/usr/bin/env python3
"""Real-time factor of the MuJoCo world: alone (unpaced, as fast as it goes), and paced at 1 kHz
under the full set of emulators with a driver-like load on every port (rFLEX velocity commands
and 10 Hz reports, PowerCube position polls over python-can slcan, the Firmata board reporting).

    python bench/bench_sim.py [--seconds 8]
"""

import argparse
import math
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for pkg in ('atrv_sim', 'atrv_common', 'atrv_base_bridge', 'clutch_arm_driver'):
    sys.path.insert(0, str(ROOT / 'src' / pkg))

import can  # noqa: E402
import serial  # noqa: E402

from atrv_base_bridge import codec as rflex  # noqa: E402
from atrv_common.config_files import config_file  # noqa: E402
from atrv_common.profiles import load_object, load_robot_geometry  # noqa: E402
from atrv_sim.arm_wiring import load_arm_wiring  # noqa: E402
from atrv_sim.sim_rig import ArmBusConfig, SimRig, SimRigConfig  # noqa: E402
from atrv_sim.world import CLUTCHED_JOINTS, World, grasp_start_pose  # noqa: E402
from clutch_arm_driver import powercube_codec as pc  # noqa: E402

ROBOT = load_robot_geometry()
HUMAN = load_object('human')
WIRING = load_arm_wiring(config_file('sim.yaml'))


def world_alone(seconds: float, pulling: bool) -> float:
    world = World(ROBOT, HUMAN, start=grasp_start_pose(ROBOT, HUMAN, 0.0, math.radians(30)))
    if pulling:   # magnet weld on, clutches open, base pulling the door
        world.arm.set_magnet(True)
        for joint in CLUTCHED_JOINTS:
            world.arm.set_pin_retracted(joint, True)
        world.base.drive(0.05, 0.0)
    n = int(seconds / world.dt_s)
    t0 = time.perf_counter()
    world.step(n)
    return n * world.dt_s / (time.perf_counter() - t0)


def driver_load(rig: SimRig, stop: threading.Event, counts: dict) -> list[threading.Thread]:
    def rflex_sender():
        port = serial.serial_for_url(str(rig.rflex_dev.link_path), baudrate=115200, timeout=0.01)
        port.write(rflex.encode_packet(rflex.brake(False)))
        port.write(rflex.encode_packet(rflex.report_request(100000, 3)))
        k = 0
        while not stop.wait(0.05):
            speed = int(0.05 * 143214)
            for axis in (0, 1):
                cmd = rflex.AxisCommand(axis, speed if axis == 0 else 0, 50000, 30000, True)
                port.write(rflex.encode_packet(rflex.axis_set_dir(cmd)))
            counts['rflex_rx_bytes'] += len(port.read(4096))
            k += 1
        port.close()

    def can_poller():
        bus = can.Bus(interface='slcan', channel=str(rig.can_dev.link_path),
                      bitrate=WIRING.can_bitrate)
        try:
            while not stop.wait(0.01):
                for module in WIRING.module_ids:
                    frame = pc.encode_get(module, pc.Param.ACT_POS)
                    bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data,
                                         is_extended_id=False))
                    if bus.recv(timeout=0.02) is not None:
                        counts['can_replies'] += 1
        finally:
            bus.shutdown()

    def firmata_reader():
        port = serial.serial_for_url(str(rig.firmata_dev.link_path), baudrate=57600, timeout=0.05)
        port.write(bytes([0xD0, 0x01, 0xF4, 0x2B, 0x01]))  # report port 0; sampling 43 ms (0x2B)
        while not stop.is_set():
            counts['firmata_rx_bytes'] += len(port.read(256))
        port.close()

    threads = [threading.Thread(target=f, daemon=True)
               for f in (rflex_sender, can_poller, firmata_reader)]
    for t in threads:
        t.start()
    return threads


def rig_paced(seconds: float, rate: float, load: bool) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        rig = SimRig(SimRigConfig(ROBOT, HUMAN, ArmBusConfig(WIRING), device_dir=tmp,
                                  real_time_rate=rate,
                                  start=grasp_start_pose(ROBOT, HUMAN, 0.0, math.radians(30))))
        counts = {'rflex_rx_bytes': 0, 'can_replies': 0, 'firmata_rx_bytes': 0}
        stop = threading.Event()
        rig.start()
        threads = driver_load(rig, stop, counts) if load else []
        time.sleep(0.5)
        rig.loop.sample_real_time_factor()
        time.sleep(seconds)
        rtf = rig.loop.sample_real_time_factor()
        stop.set()
        for t in threads:
            t.join(timeout=2)
        overruns = rig.loop.overruns
        odom = rig.world.base.wheel_odometry()[0]
        rig.close()
    return {'rtf': rtf, 'overruns': overruns, 'odom_m': odom, **counts}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=8.0)
    args = ap.parse_args()
    print(f'world alone, unpaced, idle scene:          RTF {world_alone(args.seconds, False):6.2f}')
    print(f'world alone, unpaced, pulling the door:    RTF {world_alone(args.seconds, True):6.2f}')
    r = rig_paced(args.seconds, 1.0, load=False)
    print(f"paced 1x, emulators idle:                  RTF {r['rtf']:6.3f} overruns "
          f"{r['overruns']}")
    r = rig_paced(args.seconds, 1.0, load=True)
    print(f"paced 1x, emulators + driver load:         RTF {r['rtf']:6.3f} overruns "
          f"{r['overruns']}  (rflex rx {r['rflex_rx_bytes']} B, can replies "
          f"{r['can_replies']}, firmata rx {r['firmata_rx_bytes']} B, odom {r['odom_m']:.2f} m)")
    r = rig_paced(args.seconds, 10.0, load=True)
    print(f"asked 10x, emulators + load (idle scene):  RTF {r['rtf']:6.3f}")


if __name__ == '__main__':
    main()
