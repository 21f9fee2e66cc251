"""The driver's transports against the emulators on real ptys (python-can slcan, pyserial).

No ROS here: PowerCubeBus and FirmataLink from clutch_arm_driver talk to the atrv_sim
emulators exactly as they would to the hardware, through the device paths only.
"""

import os
import threading
import time

import pytest

from atrv_sim.arm_wiring import load_arm_wiring
from atrv_sim.firmata_emulator import FirmataEmulator
from atrv_sim.plant import KinematicArm
from atrv_sim.powercube_emulator import (
    PowerCubeEmulator,
    PowerCubeEmulatorConfig,
    PowerCubeModuleConfig,
)
from atrv_sim.pty_device import PtyDevice
from atrv_sim.slcan_adapter import SlcanAdapter
from clutch_arm_driver.firmata_link import FirmataLink
from clutch_arm_driver.powercube_bus import BusConfig, PowerCubeBus, PowerCubeBusError
from clutch_arm_driver.powercube_codec import Param, PowerCubeTimeout, StateFlag
from rosharness import CONFIG, wait_until

# The arm as sim.yaml's arm_driver section wires it.
WIRING = load_arm_wiring(CONFIG / 'sim.yaml')
JOINTS = list(WIRING.joint_names)
BASE_ID, WRIST_ID, PITCH_ID = WIRING.module_ids
BASE_PIN, WRIST_PIN = WIRING.solenoid_pins
BASE_LOCK, WRIST_LOCK = WIRING.lock_sensor_pins
MAGNET = WIRING.magnet_pin


@pytest.fixture
def sim(tmp_path):
    plant = KinematicArm(JOINTS, clutched_joints=list(WIRING.clutched_joints))
    can_dev, io_dev = PtyDevice(tmp_path / 'can0'), PtyDevice(tmp_path / 'firmata')
    adapter = SlcanAdapter(can_dev)
    cubes = PowerCubeEmulator(adapter, plant, PowerCubeEmulatorConfig(tuple(
        PowerCubeModuleConfig(m, j, start_angle_rad=0.1)
        for m, j in zip(WIRING.module_ids, WIRING.joint_names)), bitrate=WIRING.can_bitrate))
    board = FirmataEmulator(io_dev, plant, WIRING.firmata_config())
    stop = threading.Event()

    def stepper():
        while not stop.wait(0.005):
            plant.step(0.005)
    threads = [threading.Thread(target=stepper, daemon=True)]
    for part in (adapter, cubes, board):
        part.start()
    threads[0].start()
    yield {'plant': plant, 'cubes': cubes, 'board': board, 'io_dev': io_dev, 'dir': tmp_path,
           'adapter': adapter}
    stop.set()
    threads[0].join(timeout=1)
    for part in (board, cubes, adapter):
        part.stop()
    can_dev.close()
    io_dev.close()


@pytest.fixture
def bus(sim):
    b = PowerCubeBus(BusConfig(interface='slcan', channel=str(sim['dir'] / 'can0'),
                               reply_timeout_s=0.05, retries=2))
    b.open()
    yield b
    b.close()
    b.close()  # idempotent


def test_an_unplugged_adapter_is_reopened_when_it_is_back(sim, bus):
    assert bus.get(BASE_ID, Param.ACT_POS) == pytest.approx(0.1)
    fds = len(os.listdir('/proc/self/fd'))
    sim['adapter'].unplug()
    wait_until(lambda: not bus.link_up, 2, 'the bus dropping the vanished interface')
    with pytest.raises(PowerCubeBusError, match='reopening'):
        bus.get(BASE_ID, Param.ACT_POS)
    assert bus.is_open and bus.stats.link_losses == 1 and bus.stats.reconnects == 0
    sim['adapter'].plug_in()        # a fresh adapter: powered up closed, no bit rate
    wait_until(lambda: bus.link_up, 5, 'the bus reopening the interface')
    assert bus.get(BASE_ID, Param.ACT_POS) == pytest.approx(0.1)
    assert bus.stats.reconnects == 1 and bus.stats.link_losses == 1
    assert sim['adapter'].bitrate == WIRING.can_bitrate and sim['adapter'].is_channel_open
    assert len(os.listdir('/proc/self/fd')) <= fds   # the dead port was closed, not leaked


def test_discovery_start_up_and_homing(sim, bus):
    assert bus.discover([*WIRING.module_ids, 5], timeout_s=0.05) == {
        module: 0x3518 for module in WIRING.module_ids}
    info = bus.read_info(WRIST_ID)
    assert info.gear_ratio == pytest.approx(160.0) and not info.state.homed
    bus.home(WRIST_ID)
    wait_until(lambda: bus.state(WRIST_ID).has(StateFlag.HOME_OK), 5, 'HOME_OK')
    assert bus.get(WRIST_ID, Param.ACT_POS) == pytest.approx(0.0)
    bus.ramp_move(WRIST_ID, 0.2, 0.8, 2.0)
    wait_until(lambda: abs(sim['plant'].motor['wrist_yaw_joint'] - 0.2) < 1e-6, 5, 'ramp')
    wait_until(lambda: bus.poll([WRIST_ID])[WRIST_ID].ramp_end, 2, 'RAMP_END in the short state')
    polled = bus.poll([BASE_ID, WRIST_ID, PITCH_ID])[WRIST_ID]
    assert polled.position_rad == pytest.approx(0.2, abs=1e-6) and not polled.moving
    assert bus.module_stats[WRIST_ID].replies >= 5


def test_silent_module_times_out_after_bounded_retries(sim, bus):
    sim['cubes'].set_silent(PITCH_ID, True)
    t0 = time.monotonic()
    with pytest.raises(PowerCubeTimeout, match='3 attempts'):
        bus.get(PITCH_ID, Param.CUBE_STATE)
    assert time.monotonic() - t0 < 1.0
    assert bus.module_stats[PITCH_ID].timeouts == 3 and bus.module_stats[PITCH_ID].retries == 2
    polled = bus.poll([BASE_ID, PITCH_ID])
    assert isinstance(polled[PITCH_ID], PowerCubeTimeout) and polled[BASE_ID].position_rad == \
        pytest.approx(0.1)


def test_garbage_on_the_bus_is_counted_and_the_bus_keeps_working(sim, bus):
    for seed in range(5):
        sim['cubes'].inject_garbage(seed=seed)
    wait_until(lambda: bus.stats.garbage_lines + bus.stats.malformed_frames
               + bus.stats.foreign_frames >= 5, 5, 'garbage counted')
    assert bus.get(BASE_ID, Param.DEF_VERSION) == 0x3518


def test_firmata_link_pins_and_reconnect(sim):
    link = FirmataLink(str(sim['dir'] / 'firmata'), output_pins=[BASE_PIN, WRIST_PIN, MAGNET],
                       input_pins=[BASE_LOCK, WRIST_LOCK])
    link.open()
    try:
        assert link.query_firmware(2.0).name == 'StandardFirmata.ino'
        assert link.wait_for_inputs(2.0) and link.digital_read(BASE_LOCK) is True
        link.digital_write(BASE_PIN, True)
        wait_until(lambda: link.digital_read(BASE_LOCK) is False, 2, 'base pin retracted')
        assert link.digital_read(WRIST_LOCK) is True
        sim['board'].inject_garbage()
        link.digital_write(MAGNET, True)
        wait_until(lambda: sim['plant'].magnet_on, 2, 'magnet on')
        wait_until(lambda: link.decoder.discarded_bytes > 0, 2, 'garbage counted')
        # the board vanishes and comes back: the link reconnects and restores its outputs
        sim['io_dev'].close()
        wait_until(lambda: not link.connected, 3, 'link notices the unplug')
        sim['plant'].set_magnet(False)
        sim['io_dev'].reopen()
        wait_until(lambda: link.connected and sim['plant'].magnet_on, 5, 'outputs restored')
        with pytest.raises(ValueError):
            link.digital_write(BASE_LOCK, True)  # an input pin
    finally:
        link.close()
