"""FirmataEmulator on a pty, spoken to with raw StandardFirmata bytes (no driver code)."""

import dataclasses
import threading
import time

import pytest
import serial

from atrv_common.waiting import wait_until
from atrv_sim.firmata_emulator import FirmataEmulator, FirmataEmulatorConfig
from atrv_sim.plant import KinematicArm
from atrv_sim.pty_device import PtyDevice

JOINTS = ['base_yaw_joint', 'wrist_yaw_joint', 'wrist_pitch_joint']
# The board under test; the raw bytes below address these pins (D8/D9 solenoids, D2/D3 lock
# sensors, D10 magnet, D4 grasp sensor).
BOARD = FirmataEmulatorConfig(solenoid_pins=(('base_yaw_joint', 8), ('wrist_yaw_joint', 9)),
                              lock_sensor_pins=(('base_yaw_joint', 2), ('wrist_yaw_joint', 3)),
                              magnet_pin=10, grasp_sensor_pin=4, boot_s=0.05)
FIRMWARE_REPORT_START = b'\xf0\x79\x02\x05'


class Host:
    def __init__(self, path):
        self.port = serial.serial_for_url(str(path), timeout=0.05)
        self.rx = bytearray()

    def send(self, data):
        self.port.write(data)

    def wait_for(self, needle: bytes, timeout_s=2.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.rx += self.port.read(256)
            if needle in self.rx:
                return True
        return False


@pytest.fixture
def board(tmp_path):
    plant = KinematicArm(JOINTS, clutched_joints=JOINTS[:2], pin_travel_s=0.08)
    dev = PtyDevice(tmp_path / 'firmata')
    emu = FirmataEmulator(dev, plant, BOARD)
    emu.start()
    stop = threading.Event()

    def stepper():
        while not stop.wait(0.005):    # the plant's clock: 5 ms of travel per 5 ms
            plant.step(0.005)
    t = threading.Thread(target=stepper, daemon=True)
    t.start()
    host = Host(tmp_path / 'firmata')
    assert host.wait_for(FIRMWARE_REPORT_START) and host.wait_for(b'\xf7')  # reset on open
    host.rx.clear()
    yield emu, plant, host
    stop.set()
    t.join(timeout=1)
    host.port.close()
    emu.stop()
    dev.close()


def setup_pins(host):
    for pin, mode in ((8, 1), (9, 1), (10, 1), (2, 0), (3, 0)):
        host.send(bytes([0xF4, pin, mode]))
    host.send(b'\xd0\x01')


def test_version_and_firmware_queries(board):
    _, _, host = board
    host.send(b'\xf9')
    assert host.wait_for(b'\xf9\x02\x05')
    host.rx.clear()
    host.send(b'\xf0\x79\xf7')
    assert host.wait_for(b'S\x00t\x00a\x00n\x00d\x00a\x00r\x00d\x00') and host.wait_for(b'\xf7')


def test_pin_lock_sensors_follow_the_solenoid_after_the_travel_time(board):
    emu, plant, host = board
    setup_pins(host)
    assert host.wait_for(b'\x90\x0c\x00')  # reported at once: both pins locked (D2, D3)
    host.rx.clear()
    host.send(b'\x91\x03\x00')  # D8, D9 high: retract both
    assert host.wait_for(b'\x90\x00\x00')
    assert plant._retract_cmd['base_yaw_joint'] and plant._retract_cmd['wrist_yaw_joint']
    wait_until(lambda: plant._pin_pos['base_yaw_joint'] == 0.0, 2.0, 'the base pin fully out')
    # joint held away: releasing the solenoid does not lock until the joint comes back
    plant.push_joint('wrist_yaw_joint', 0.4)
    host.rx.clear()
    t_release = time.monotonic()
    host.send(b'\x91\x00\x00')
    assert host.wait_for(b'\x90\x04\x00')  # only D2 (base) locks, once its pin is back in:
    # the plant steps no faster than real time, so that takes the travel time (less one step)
    assert time.monotonic() - t_release >= plant.pin_travel_s - 0.005
    assert not host.wait_for(b'\x90\x0c\x00', timeout_s=0.3)
    plant.push_joint('wrist_yaw_joint', None)
    assert host.wait_for(b'\x90\x0c\x00', timeout_s=3.0)


def test_stuck_pin_never_reports_locked(board):
    emu, plant, host = board
    setup_pins(host)
    host.send(b'\x91\x03\x00')
    assert host.wait_for(b'\x90\x00\x00')
    plant.stuck_pins = {'base_yaw_joint', 'wrist_yaw_joint'}
    host.rx.clear()
    host.send(b'\x91\x00\x00')
    assert not host.wait_for(b'\x90\x04', timeout_s=0.5)


def test_magnet_pin_and_garbage_tolerance(board):
    emu, plant, host = board
    setup_pins(host)
    # junk (a stray data byte, an unknown command, a sysex cut short), then magnet on (D10)
    host.send(b'\x55\xa3\xf0\x01\x02' + b'\x91\x04\x00')
    wait_until(lambda: plant.magnet_on, 2.0, 'magnet on after the junk')
    assert emu.stats['unknown_bytes'] == 5
    # and the board's own garbage reaches the host as sent
    host.rx.clear()
    garbage = bytes([0x55, 0xF0, 0x79, 0x02, 0x33])
    assert emu.inject_garbage(garbage) == len(garbage)
    assert host.wait_for(garbage)


def test_grasp_sensor_input_follows_the_plant_grasp(board):
    emu, plant, host = board
    setup_pins(host)
    host.send(bytes([0xF4, 4, 0]))                 # D4 input: the grasp-contact sensor
    host.send(b'\xd0\x01')
    assert host.wait_for(b'\x90\x0c\x00')          # pins locked (D2, D3), no contact (D4 low)
    host.rx.clear()
    host.send(b'\x91\x04\x00')                     # magnet on (D10): the plate is held
    assert host.wait_for(b'\x90\x1c\x00')          # D4 reports HIGH
    host.rx.clear()
    plant.magnet_works = False                     # the plate slips off (weak magnet)
    assert host.wait_for(b'\x90\x0c\x00')          # D4 LOW again, magnet still on
    assert plant.magnet_on


def test_no_grasp_sensor_pin_reads_low(tmp_path):
    plant = KinematicArm(JOINTS, clutched_joints=JOINTS[:2])
    plant.set_magnet(True)
    dev = PtyDevice(tmp_path / 'firmata')
    emu = FirmataEmulator(dev, plant, dataclasses.replace(BOARD, grasp_sensor_pin=None))
    emu.pin_modes[4] = 0
    try:
        assert plant.grasp_attached() and not emu._pin_level(4)
    finally:
        dev.close()


def test_opening_the_port_resets_the_board_outputs_off_input_ignored_until_it_announces(tmp_path):
    plant = KinematicArm(JOINTS, clutched_joints=JOINTS[:2])
    dev = PtyDevice(tmp_path / 'firmata')
    emu = FirmataEmulator(dev, plant, dataclasses.replace(BOARD, boot_s=0.4))
    emu.start()
    host = Host(tmp_path / 'firmata')
    try:
        assert host.wait_for(FIRMWARE_REPORT_START, timeout_s=2.0)
        host.send(bytes([0xF4, 10, 1]) + b'\x91\x04\x00')     # D10 output, magnet on
        wait_until(lambda: plant.magnet_on, 2.0, 'magnet on')
        host.port.close()                        # closing changes nothing: outputs stay latched
        assert plant.magnet_on and emu.stats['resets'] == 2   # power-up + first open
        t_open = time.monotonic()
        host = Host(tmp_path / 'firmata')        # opening resets: magnet off, modes lost
        wait_until(lambda: emu.stats['resets'] == 3, 1.0, 'reset on open')
        assert not plant.magnet_on and emu.pin_modes == {}
        host.send(bytes([0xF4, 10, 1]) + b'\x91\x04\x00' + b'\xf0\x79\xf7')  # during boot
        assert host.wait_for(FIRMWARE_REPORT_START, timeout_s=2.0)   # the announce, unasked
        assert time.monotonic() - t_open >= 0.4 - 0.06
        host.wait_for(b'\xf7')
        assert not plant.magnet_on and emu.stats['bytes_ignored_booting'] >= 6
        assert not host.wait_for(FIRMWARE_REPORT_START * 2, timeout_s=0.2)  # query was ignored
    finally:
        host.port.close()
        emu.stop()
        dev.close()


def test_pins_the_board_does_not_have_are_never_reported(board):
    emu, _, host = board
    host.send(bytes([0xF4, 25, 0]) + b'\xd3\x01' + bytes([0xF0, 0x6D, 25, 0xF7]))
    host.send(bytes([0xF0, 0x6D, 2, 0xF7]))     # an existing pin answers
    assert host.wait_for(bytes([0xF0, 0x6E, 2]))
    assert not host.wait_for(b'\x93', timeout_s=0.1) and 25 not in emu.pin_modes
    assert bytes([0xF0, 0x6E, 25]) not in host.rx
