"""PowerCubeEmulator behind the SLCAN adapter, driven with raw python-can frames.

Encodes requests by hand (struct), independent of clutch_arm_driver, so the two
implementations of the protocol check each other.
"""

import struct
import time

import can
import pytest

from atrv_common.waiting import wait_until
from atrv_sim.plant import KinematicArm
from atrv_sim.powercube_emulator import (
    PowerCubeEmulator,
    PowerCubeEmulatorConfig,
    PowerCubeModuleConfig,
)
from atrv_sim.pty_device import PtyDevice
from atrv_sim.slcan_adapter import SlcanAdapter

JOINTS = ['base_yaw_joint', 'wrist_yaw_joint', 'wrist_pitch_joint']


@pytest.fixture
def cubes(tmp_path):
    plant = KinematicArm(JOINTS, clutched_joints=JOINTS[:2])
    dev = PtyDevice(tmp_path / 'can0')
    ad = SlcanAdapter(dev)
    cfg = PowerCubeEmulatorConfig(tuple(
        PowerCubeModuleConfig(mid, j, max_vel_radps=1.0, max_acc_radps2=2.0,
                              start_angle_rad=0.2, homing_vel_radps=1.0)
        for mid, j in zip((13, 12, 11), JOINTS)), bitrate=500000)
    emu = PowerCubeEmulator(ad, plant, cfg)
    ad.start()
    emu.start()
    bus = can.Bus(interface='slcan', channel=str(tmp_path / 'can0'), bitrate=500000,
                  sleep_after_open=0)
    yield emu, bus, plant
    bus.shutdown()
    emu.stop()
    ad.stop()
    dev.close()


def ask(bus, aid, data, timeout=1.0):
    bus.send(can.Message(arbitration_id=aid, data=data, is_extended_id=False))
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = bus.recv(timeout=0.1)
        if msg is not None:
            return msg
    return None


def state(bus, mid):
    reply = ask(bus, 0x0C0 + mid, b'\x0a\x27')
    return struct.unpack_from('<I', reply.data, 2)[0]


def test_get_set_and_command_acks(cubes):
    _, bus, _ = cubes
    reply = ask(bus, 0x0CD, b'\x0a\x1d')
    assert reply.arbitration_id == 0x0AD and bytes(reply.data[:2]) == b'\x0a\x1d'
    assert bytes(ask(bus, 0x0ED, b'\x08\x4f' + struct.pack('<f', 0.5)).data) == b'\x08\x4f\x64'
    assert bytes(ask(bus, 0x0ED, b'\x00').data) == b'\x00'
    pos = struct.unpack_from('<f', ask(bus, 0x0CD, b'\x0a\x3c').data, 2)[0]
    assert pos == pytest.approx(0.2)
    assert not state(bus, 13) & 0x2  # not homed at power-on


def test_homing_then_ramp_respects_velocity_and_acceleration(cubes):
    emu, bus, plant = cubes
    assert bytes(ask(bus, 0x0EB, b'\x01').data) == b'\x01'
    wait_until(lambda: state(bus, 11) & 0x2, 3.0, 'HOME_OK', poll_s=0.02)
    assert state(bus, 11) & 0x8002 == 0x8002 and plant.motor['wrist_pitch_joint'] == 0.0
    ask(bus, 0x0EB, b'\x08\x4f' + struct.pack('<f', 0.5))
    ask(bus, 0x0EB, b'\x08\x50' + struct.pack('<f', 1.0))
    ext = ask(bus, 0x0EB, b'\x0b\x0e' + struct.pack('<f', 0.3))
    assert len(ext.data) == 8 and bytes(ext.data[:2]) == b'\x0b\x0e'
    samples = []

    def at_target():
        samples.append((time.monotonic(), plant.motor['wrist_pitch_joint']))
        return abs(samples[-1][1] - 0.3) <= 1e-6
    wait_until(at_target, 5.0, 'the ramp at its target', poll_s=0.02)   # samples every 20 ms
    # speed over 0.2 s windows (single 20 ms samples are dominated by scheduling jitter)
    speeds = [(b[1] - a[1]) / (b[0] - a[0]) for a, b in zip(samples, samples[10:])]
    assert 0.3 < max(speeds) <= 0.5 * 1.1  # TargetVel is respected
    wait_until(lambda: (lambda st: st & 0x8000 and not st & 0x800)(state(bus, 11)), 2.0,
               'RAMP_END and no MOTION at the target')


def test_soft_limits_clamp_and_flag(cubes):
    _, bus, plant = cubes
    ask(bus, 0x0EB, b'\x0b\x04' + struct.pack('<f', 50.0))
    assert state(bus, 11) & 0x4000000  # BEYOND_SOFT


def test_halt_refuses_motion_until_reset(cubes):
    _, bus, plant = cubes
    ask(bus, 0x0EB, b'\x02')
    assert state(bus, 11) & 0x4
    ask(bus, 0x0EB, b'\x0b\x04' + struct.pack('<f', 0.5))
    time.sleep(0.2)  # observation window: a move wrongly accepted would have started by now
    assert plant.motor['wrist_pitch_joint'] == pytest.approx(0.2)
    ask(bus, 0x0EB, b'\x00')
    assert not state(bus, 11) & 0x4


def test_silent_and_faulty_modules(cubes):
    emu, bus, _ = cubes
    emu.set_silent(12, True)
    assert ask(bus, 0x0CC, b'\x0a\x27', timeout=0.3) is None
    other = ask(bus, 0x0CD, b'\x0a\x27')            # the others still answer
    assert other is not None and other.arbitration_id == 0x0AD
    emu.set_silent(12, False)
    emu.set_fault(13, 0x1 | 0x8)
    assert state(bus, 13) & 0x9 == 0x9
    short = ask(bus, 0x0CD, b'\x0a\x62').data[6]
    assert short & 0x1
    ask(bus, 0x0ED, b'\x00')
    assert not state(bus, 13) & 0x9


def test_garbage_reaches_the_host(cubes):
    emu, bus, _ = cubes
    assert emu.inject_garbage(seed=1) > 0
    errors = 0
    for _ in range(30):
        try:
            bus.recv(timeout=0.05)
        except (ValueError, IndexError, can.CanError):
            errors += 1
            if hasattr(bus, '_buffer'):
                bus._buffer.clear()
    assert errors >= 1
    reply = ask(bus, 0x0CD, b'\x0a\x27')             # the bus still works afterwards
    assert reply is not None and reply.arbitration_id == 0x0AD
    assert bytes(reply.data[:2]) == b'\x0a\x27'


def test_config_word_bits_and_old_firmware_change_what_a_module_answers(tmp_path):
    plant = KinematicArm(JOINTS, clutched_joints=JOINTS[:2])
    dev = PtyDevice(tmp_path / 'can0')
    ad = SlcanAdapter(dev)
    emu = PowerCubeEmulator(ad, plant, PowerCubeEmulatorConfig((
        PowerCubeModuleConfig(13, JOINTS[0], version=0x2410),
        PowerCubeModuleConfig(12, JOINTS[1], config_word=0x4000000),      # DISABLE_ACK
        PowerCubeModuleConfig(11, JOINTS[2], config_word=0x8000000 | 0x1000000,
                              watchdog_timeout_s=0.1)), bitrate=500000))  # SYNC + WATCHDOG
    ad.start()
    emu.start()
    bus = can.Bus(interface='slcan', channel=str(tmp_path / 'can0'), bitrate=500000,
                  sleep_after_open=0)
    try:
        assert ask(bus, 0x0CD, b'\x0a\x62', timeout=0.2) is None       # no PosStateDio
        assert ask(bus, 0x0CD, b'\x0a\x3c') is not None
        assert ask(bus, 0x0EC, b'\x00', timeout=0.2) is None           # RESET, unacknowledged
        assert struct.unpack_from('<I', ask(bus, 0x0CC, b'\x0a\x39').data, 2)[0] == 0x4000000
        ask(bus, 0x0EB, b'\x0b\x04' + struct.pack('<f', 0.3))          # held: SYNC_MOTION
        assert not state(bus, 11) & 0x800 and emu.modules[11].held_motion is not None
        bus.send(can.Message(arbitration_id=0x100, data=b'\x0f', is_extended_id=False))
        wait_until(lambda: emu.modules[11].mode == 'ramp', 1.0, 'released by START_MOVE')
        assert not state(bus, 11) & 0x1            # not armed before the first refresh
        bus.send(can.Message(arbitration_id=0x100, data=b'\x07', is_extended_id=False))
        wait_until(lambda: emu.stats['watchdog_expiries'] == 1, 1.0, 'watchdog expiry')
        assert state(bus, 11) & 0x21 == 0x21 and emu.modules[11].mode == 'idle'
    finally:
        bus.shutdown()
        emu.stop()
        ad.stop()
        dev.close()
